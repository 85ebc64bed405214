//! SBP framing: preamble, header, payload, CRC-16/XMODEM, and a streaming framer with
//! byte-wise resynchronisation.
//!
//! Wire layout of one frame (all integers little-endian):
//!
//! ```text
//! 0x55 | msg_type u16 | sender u16 | length u8 | payload[length] | crc u16
//! ```
//!
//! The CRC is CRC-16/XMODEM (poly 0x1021, init 0, no reflection) over `msg_type..payload`, i.e.
//! everything but the preamble and the CRC itself.
//!
//! # Resynchronisation policy
//!
//! The framer looks for the preamble byte `0x55`. Bytes before it are skipped (one
//! `"garbage"` skip per run, the byte count under `"garbage_bytes"`). At a preamble it waits for
//! the header and the `length` it announces; when the CRC then fails, it counts one
//! `"bad_crc"` and restarts the search **at the byte right after that preamble**, not after the
//! whole bogus frame. A `0x55` inside a payload, or a corrupted length byte, can make a false
//! frame that overlaps real ones; skipping the whole false frame would lose those real frames.
//! This is the same policy as the reference decode (`shared/tools/sbp_ref.py`).
//!
//! A frame of message type 0 (no such message exists) is refused the same way, as
//! `"bad_type"`: with an initial CRC value of 0, a `0x55` followed by seven zero bytes is a
//! frame with a "good" CRC, and such runs occur inside real payloads.
//!
//! At the end of the input ([`Framer::finish`]) a candidate frame that cannot complete is not a
//! frame: the search goes on one byte after its preamble, so that real frames after a false
//! long `length` are still found; what remains is counted as `"truncated"`.
use lidarnav_core::SkipStats;

/// Preamble byte of every SBP frame.
pub const PREAMBLE: u8 = 0x55;
/// Bytes before the payload: preamble, type, sender, length.
pub const HEADER_LEN: usize = 6;
/// Bytes of the CRC after the payload.
pub const CRC_LEN: usize = 2;
/// Largest payload a frame can carry.
pub const MAX_PAYLOAD_LEN: usize = 255;
/// Largest frame.
pub const MAX_FRAME_LEN: usize = HEADER_LEN + MAX_PAYLOAD_LEN + CRC_LEN;

const XMODEM: crc::Crc<u16, crc::Table<16>> =
    crc::Crc::<u16, crc::Table<16>>::new(&crc::CRC_16_XMODEM);

/// CRC-16/XMODEM of `bytes`, as SBP computes it over type, sender, length and payload.
pub fn crc16_xmodem(bytes: &[u8]) -> u16 {
    XMODEM.checksum(bytes)
}

/// One frame whose CRC checked, with its position in the stream.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawFrame {
    /// Byte offset of the preamble from the start of everything pushed into the framer.
    pub offset: u64,
    pub msg_type: u16,
    pub sender: u16,
    pub payload: Vec<u8>,
    pub crc: u16,
}

impl RawFrame {
    /// The frame's wire bytes (preamble to CRC).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(HEADER_LEN + self.payload.len() + CRC_LEN);
        v.push(PREAMBLE);
        v.extend_from_slice(&self.msg_type.to_le_bytes());
        v.extend_from_slice(&self.sender.to_le_bytes());
        // The framer only builds frames whose length came from a u8.
        v.push(self.payload.len().min(MAX_PAYLOAD_LEN) as u8);
        v.extend_from_slice(&self.payload);
        v.extend_from_slice(&self.crc.to_le_bytes());
        v
    }
}

/// A frame found in the framer's buffer, borrowed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameRef<'a> {
    pub offset: u64,
    pub msg_type: u16,
    pub sender: u16,
    pub payload: &'a [u8],
    pub crc: u16,
}

impl FrameRef<'_> {
    pub fn to_owned(&self) -> RawFrame {
        RawFrame {
            offset: self.offset,
            msg_type: self.msg_type,
            sender: self.sender,
            payload: self.payload.to_vec(),
            crc: self.crc,
        }
    }
}

/// Streaming SBP framer: push bytes as serial reads arrive, take frames out.
///
/// Frames may be split across pushes or several may arrive in one push. Skips are counted in
/// [`Framer::skips`] (kinds `garbage`, `garbage_bytes`, `bad_crc`, `bad_type`, `truncated`; positions are
/// byte offsets in the stream).
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    /// Index in `buf` of the next byte to look at.
    start: usize,
    /// Stream offset of `buf[0]`.
    base: u64,
    /// Length of the current run of garbage bytes and where it began.
    garbage_run: u64,
    garbage_at: u64,
    eof: bool,
    skips: SkipStats,
    frames: u64,
}

impl Framer {
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends bytes read from the stream.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 && (self.start >= self.buf.len() / 2 || self.start > 1 << 16) {
            self.buf.drain(..self.start);
            self.base += self.start as u64;
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Marks the end of the stream: incomplete candidates are given up (see the module docs).
    pub fn finish(&mut self) {
        self.eof = true;
    }

    /// Skips counted so far.
    pub fn skips(&self) -> &SkipStats {
        &self.skips
    }

    /// Frames returned so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Stream offset of the next byte not yet consumed.
    pub fn position(&self) -> u64 {
        self.base + self.start as u64
    }

    /// Bytes pushed but not yet consumed.
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.start
    }

    fn flush_garbage(&mut self) {
        if self.garbage_run > 0 {
            self.skips.record(
                "garbage",
                self.garbage_at,
                format!("{} bytes without a valid SBP frame", self.garbage_run),
            );
            self.skips.add("garbage_bytes", self.garbage_run);
            self.garbage_run = 0;
        }
    }

    fn skip_bytes(&mut self, n: usize) {
        if self.garbage_run == 0 {
            self.garbage_at = self.position();
        }
        self.garbage_run += n as u64;
        self.start += n;
    }

    /// The next frame whose CRC checks, or `None` when more bytes are needed (or, after
    /// [`Framer::finish`], when the stream is exhausted).
    pub fn next_frame(&mut self) -> Option<FrameRef<'_>> {
        loop {
            let avail = &self.buf[self.start..];
            let Some(p) = avail.iter().position(|&b| b == PREAMBLE) else {
                let n = avail.len();
                self.skip_bytes(n);
                if self.eof {
                    self.flush_garbage();
                }
                return None;
            };
            if p > 0 {
                self.skip_bytes(p);
            }
            let avail = &self.buf[self.start..];
            let complete = avail.len() >= HEADER_LEN
                && avail.len() >= HEADER_LEN + avail[5] as usize + CRC_LEN;
            if !complete {
                if !self.eof {
                    return None;
                }
                if avail.len() < HEADER_LEN + CRC_LEN {
                    // Too short for any frame: the tail of the stream.
                    let n = avail.len();
                    if n > 0 {
                        self.flush_garbage();
                        self.skips.record(
                            "truncated",
                            self.position(),
                            format!("{n} bytes at the end of the stream"),
                        );
                        self.skips.add("garbage_bytes", n as u64);
                        self.start += n;
                    }
                    return None;
                }
                // A false preamble (or a truncated frame): search on from the next byte.
                self.skip_bytes(1);
                continue;
            }
            let len = avail[5] as usize;
            let body_end = HEADER_LEN + len;
            let given = u16::from_le_bytes([avail[body_end], avail[body_end + 1]]);
            let computed = crc16_xmodem(&avail[1..body_end]);
            if given != computed {
                let ty = u16::from_le_bytes([avail[1], avail[2]]);
                let at = self.position();
                self.flush_garbage();
                self.skips.record(
                    "bad_crc",
                    at,
                    format!(
                        "frame type {ty} length {len}: crc 0x{given:04x}, computed 0x{computed:04x}"
                    ),
                );
                // Byte-wise resync: the preamble byte itself is the skipped byte.
                self.skip_bytes(1);
                continue;
            }
            if avail[1] == 0 && avail[2] == 0 {
                // Message type 0 does not exist; `55 00 00 00 00 00 00 00` (zeros have CRC 0)
                // turns up wherever a 0x55 is followed by zeros, e.g. inside payloads.
                let at = self.position();
                self.flush_garbage();
                self.skips.record(
                    "bad_type",
                    at,
                    format!("frame of message type 0, length {len}"),
                );
                self.skip_bytes(1);
                continue;
            }
            self.flush_garbage();
            let offset = self.position();
            let s = self.start;
            self.start += body_end + CRC_LEN;
            self.frames += 1;
            let b = &self.buf[s..s + body_end];
            return Some(FrameRef {
                offset,
                msg_type: u16::from_le_bytes([b[1], b[2]]),
                sender: u16::from_le_bytes([b[3], b[4]]),
                payload: &b[HEADER_LEN..body_end],
                crc: given,
            });
        }
    }
}

/// Builds a frame around `payload` (at most 255 bytes), computing the CRC.
pub fn build_frame(msg_type: u16, sender: u16, payload: &[u8]) -> Option<Vec<u8>> {
    if payload.len() > MAX_PAYLOAD_LEN {
        return None;
    }
    let mut v = Vec::with_capacity(HEADER_LEN + payload.len() + CRC_LEN);
    v.push(PREAMBLE);
    v.extend_from_slice(&msg_type.to_le_bytes());
    v.extend_from_slice(&sender.to_le_bytes());
    v.push(payload.len() as u8);
    v.extend_from_slice(payload);
    let crc = crc16_xmodem(&v[1..]);
    v.extend_from_slice(&crc.to_le_bytes());
    Some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xmodem_check_value() {
        // The catalogue check value of CRC-16/XMODEM.
        assert_eq!(crc16_xmodem(b"123456789"), 0x31c3);
    }

    #[test]
    fn false_preamble_with_long_length_does_not_hide_frames() {
        let real = build_frame(0xffff, 0x42, &[1, 2, 3, 4]).unwrap();
        // 0x55 then a header announcing 200 bytes, then a real frame, then the end of stream.
        let mut s = vec![0x55, 0x01, 0x02, 0x03, 0x04, 200];
        s.extend_from_slice(&real);
        let mut f = Framer::new();
        f.push(&s);
        assert!(f.next_frame().is_none());
        f.finish();
        let fr = f.next_frame().unwrap().to_owned();
        assert_eq!(fr.offset, 6);
        assert_eq!(fr.to_bytes(), real);
        assert!(f.next_frame().is_none());
        assert_eq!(f.skips().count("garbage"), 1);
        assert_eq!(f.skips().count("garbage_bytes"), 6);
    }
}
