//! MIP packet framing: sync bytes, header, fields, Fletcher-16, and a streaming framer.
//!
//! Wire layout of one packet:
//!
//! ```text
//! 0x75 0x65 | descriptor set u8 | payload length u8 | payload | checksum (2 bytes)
//! payload = field*, field = length u8 (including these 2 bytes) | descriptor u8 | data
//! ```
//!
//! The checksum is a Fletcher-16 over the header and the payload (everything but itself): two
//! 8-bit running sums, sent as the first sum then the second. Field data are big-endian.
//!
//! # Resynchronisation policy
//!
//! The framer looks for the sync pair `0x75 0x65`. Bytes before it are skipped (one `"garbage"`
//! skip per run, the byte count under `"garbage_bytes"`). At a sync pair it waits for the header
//! and the payload length it announces; when the checksum then fails it counts one
//! `"bad_checksum"` and restarts the search **at the byte right after the failed `0x75`**, not
//! after the announced packet: a corrupted length byte or a `0x75 0x65` inside a payload
//! must not swallow the real packets that follow. A candidate whose checksum is good but whose
//! fields do not tile the payload exactly (every field length ≥ 2, lengths summing to the
//! payload length) is taken for a false sync too: one `"bad_fields"`, and the search restarts
//! at the next byte. Fletcher-16 (mod 256) is weak: a random candidate passes one time in
//! 65 536, and some double errors pass too (two flips of bit 7 an even number of bytes apart
//! cancel in both sums). The tiling check makes a false packet far less likely; a corrupted
//! packet that still checks and tiles cannot be told from a good one.
//!
//! At the end of the input ([`Framer::finish`]) an incomplete candidate is given up and the
//! search goes on one byte after its `0x75`; what remains (shorter than the smallest packet) is
//! counted as `"truncated"`.
use lidarnav_core::SkipStats;

pub const SYNC1: u8 = 0x75;
pub const SYNC2: u8 = 0x65;
/// Sync, descriptor set and payload length.
pub const HEADER_LEN: usize = 4;
pub const CHECKSUM_LEN: usize = 2;
pub const MAX_PAYLOAD_LEN: usize = 255;
/// Largest data in one field (its length byte counts the 2 header bytes).
pub const MAX_FIELD_DATA_LEN: usize = 253;

/// MIP's Fletcher-16 over `bytes`: `(sum1 << 8) | sum2`, sent big-endian (sum1 first).
pub fn fletcher16(bytes: &[u8]) -> u16 {
    let (mut a, mut b) = (0u8, 0u8);
    for &x in bytes {
        a = a.wrapping_add(x);
        b = b.wrapping_add(a);
    }
    (u16::from(a) << 8) | u16::from(b)
}

/// One field of a packet, borrowed: its descriptor and its data (without the 2 header bytes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FieldRef<'a> {
    pub descriptor: u8,
    pub data: &'a [u8],
}

/// A packet whose checksum checked, borrowed from the framer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PacketRef<'a> {
    /// Byte offset of the `0x75` in the stream.
    pub offset: u64,
    pub descriptor_set: u8,
    pub payload: &'a [u8],
    pub checksum: u16,
}

/// Fields do not tile a payload: at `at` (offset in the payload) a field's length byte says
/// `len`, with `remaining` bytes left.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("field at payload offset {at}: length byte {len} with {remaining} bytes left")]
pub struct FieldLayoutError {
    pub at: usize,
    pub len: u8,
    pub remaining: usize,
}

/// Iterates over the fields of a payload, checking that they tile it exactly.
pub fn fields(payload: &[u8]) -> FieldIter<'_> {
    FieldIter {
        payload,
        pos: 0,
        failed: false,
    }
}

/// Iterator returned by [`fields`].
#[derive(Clone, Debug)]
pub struct FieldIter<'a> {
    payload: &'a [u8],
    pos: usize,
    failed: bool,
}

impl<'a> Iterator for FieldIter<'a> {
    type Item = Result<FieldRef<'a>, FieldLayoutError>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.pos >= self.payload.len() {
            return None;
        }
        let rest = &self.payload[self.pos..];
        let len = rest[0];
        if (len as usize) < 2 || len as usize > rest.len() {
            self.failed = true;
            return Some(Err(FieldLayoutError {
                at: self.pos,
                len,
                remaining: rest.len(),
            }));
        }
        self.pos += len as usize;
        Some(Ok(FieldRef {
            descriptor: rest[1],
            data: &rest[2..len as usize],
        }))
    }
}

impl<'a> PacketRef<'a> {
    /// The packet's fields (see [`fields`]).
    pub fn fields(&self) -> FieldIter<'a> {
        fields(self.payload)
    }

    /// The packet's wire bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(HEADER_LEN + self.payload.len() + CHECKSUM_LEN);
        v.extend_from_slice(&[
            SYNC1,
            SYNC2,
            self.descriptor_set,
            self.payload.len().min(MAX_PAYLOAD_LEN) as u8,
        ]);
        v.extend_from_slice(self.payload);
        v.extend_from_slice(&self.checksum.to_be_bytes());
        v
    }
}

/// Why a packet cannot be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    #[error("field 0x{descriptor:02x}: {len} data bytes, at most {MAX_FIELD_DATA_LEN} fit")]
    FieldTooLong { descriptor: u8, len: usize },
    #[error("packet payload of {len} bytes, at most {MAX_PAYLOAD_LEN} fit")]
    PayloadTooLong { len: usize },
    #[error(
        "field 0x{descriptor:02x} belongs to data set 0x{field_set:02x}, not 0x{packet_set:02x}"
    )]
    WrongDescriptorSet {
        descriptor: u8,
        field_set: u8,
        packet_set: u8,
    },
    #[error("shared field 0x{descriptor:02x} in command set 0x{packet_set:02x}: only data sets (>= 0x80) have shared fields")]
    SharedOutsideDataSet { descriptor: u8, packet_set: u8 },
}

/// Builds a finished packet (checksum included) from raw fields `(descriptor, data)`.
pub fn build_packet(descriptor_set: u8, fields: &[(u8, &[u8])]) -> Result<Vec<u8>, EncodeError> {
    let mut v = Vec::with_capacity(HEADER_LEN + CHECKSUM_LEN + 64);
    v.extend_from_slice(&[SYNC1, SYNC2, descriptor_set, 0]);
    for &(d, data) in fields {
        if data.len() > MAX_FIELD_DATA_LEN {
            return Err(EncodeError::FieldTooLong {
                descriptor: d,
                len: data.len(),
            });
        }
        v.push((data.len() + 2) as u8);
        v.push(d);
        v.extend_from_slice(data);
    }
    finish_packet(v)
}

/// Sets the length byte and appends the checksum of a buffer that holds the 4 header bytes
/// followed by the payload.
pub(crate) fn finish_packet(mut v: Vec<u8>) -> Result<Vec<u8>, EncodeError> {
    let len = v.len() - HEADER_LEN;
    if len > MAX_PAYLOAD_LEN {
        return Err(EncodeError::PayloadTooLong { len });
    }
    v[3] = len as u8;
    let c = fletcher16(&v);
    v.extend_from_slice(&c.to_be_bytes());
    Ok(v)
}

/// Streaming MIP framer: push bytes as serial reads arrive, take packets out.
///
/// Packets may be split across pushes or several may arrive in one push. Skips are counted in
/// [`Framer::skips`] (kinds `garbage`, `garbage_bytes`, `bad_checksum`, `bad_fields`,
/// `truncated`; positions
/// are byte offsets in the stream). See the module docs for the resync policy.
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    start: usize,
    base: u64,
    garbage_run: u64,
    garbage_at: u64,
    eof: bool,
    skips: SkipStats,
    packets: u64,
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

    /// Marks the end of the stream.
    pub fn finish(&mut self) {
        self.eof = true;
    }

    pub fn skips(&self) -> &SkipStats {
        &self.skips
    }

    /// Packets returned so far.
    pub fn packets(&self) -> u64 {
        self.packets
    }

    /// Stream offset of the next byte not yet consumed.
    pub fn position(&self) -> u64 {
        self.base + self.start as u64
    }

    fn flush_garbage(&mut self) {
        if self.garbage_run > 0 {
            self.skips.record(
                "garbage",
                self.garbage_at,
                format!("{} bytes without a valid MIP packet", self.garbage_run),
            );
            self.skips.add("garbage_bytes", self.garbage_run);
            self.garbage_run = 0;
        }
    }

    fn skip_bytes(&mut self, n: usize) {
        if n == 0 {
            return;
        }
        if self.garbage_run == 0 {
            self.garbage_at = self.position();
        }
        self.garbage_run += n as u64;
        self.start += n;
    }

    /// The next packet whose checksum checks, or `None` when more bytes are needed (or, after
    /// [`Framer::finish`], when the stream is exhausted).
    pub fn next_packet(&mut self) -> Option<PacketRef<'_>> {
        loop {
            let avail = &self.buf[self.start..];
            let Some(p) = avail.iter().position(|&b| b == SYNC1) else {
                let n = avail.len();
                self.skip_bytes(n);
                if self.eof {
                    self.flush_garbage();
                }
                return None;
            };
            self.skip_bytes(p);
            let avail = &self.buf[self.start..];
            if avail.len() >= 2 && avail[1] != SYNC2 {
                self.skip_bytes(1);
                continue;
            }
            let complete = avail.len() >= HEADER_LEN
                && avail.len() >= HEADER_LEN + avail[3] as usize + CHECKSUM_LEN;
            if !complete {
                if !self.eof {
                    return None;
                }
                if avail.len() < HEADER_LEN + CHECKSUM_LEN {
                    let n = avail.len();
                    self.flush_garbage();
                    self.skips.record(
                        "truncated",
                        self.position(),
                        format!("{n} bytes at the end of the stream"),
                    );
                    self.skips.add("garbage_bytes", n as u64);
                    self.start += n;
                    return None;
                }
                self.skip_bytes(1);
                continue;
            }
            let body_end = HEADER_LEN + avail[3] as usize;
            let given = u16::from_be_bytes([avail[body_end], avail[body_end + 1]]);
            let computed = fletcher16(&avail[..body_end]);
            if given != computed {
                let set = avail[2];
                let len = avail[3];
                let at = self.position();
                self.flush_garbage();
                self.skips.record(
                    "bad_checksum",
                    at,
                    format!(
                        "descriptor set 0x{set:02x} length {len}: checksum 0x{given:04x}, computed 0x{computed:04x}"
                    ),
                );
                self.skip_bytes(1);
                continue;
            }
            if let Some(Err(e)) = fields(&avail[HEADER_LEN..body_end]).find(|f| f.is_err()) {
                // A good checksum but fields that do not tile the payload: taken for a false
                // sync (Fletcher-16 passes one random candidate in 65 536), resync byte-wise.
                let set = avail[2];
                let at = self.position();
                self.flush_garbage();
                self.skips
                    .record("bad_fields", at, format!("descriptor set 0x{set:02x}: {e}"));
                self.skip_bytes(1);
                continue;
            }
            self.flush_garbage();
            let offset = self.position();
            let s = self.start;
            self.start += body_end + CHECKSUM_LEN;
            self.packets += 1;
            let b = &self.buf[s..s + body_end];
            return Some(PacketRef {
                offset,
                descriptor_set: b[2],
                payload: &b[HEADER_LEN..],
                checksum: given,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fletcher_of_empty_ping_reply_header() {
        // mip_sdk's "Empty packet with checksum" [75650100DB05].
        assert_eq!(fletcher16(&[0x75, 0x65, 0x01, 0x00]), 0xDB05);
    }

    #[test]
    fn fields_must_tile_the_payload() {
        assert!(fields(&[2, 1, 3, 9, 1]).all(|f| f.is_ok()));
        let r: Vec<_> = fields(&[2, 1, 4, 9, 1]).collect();
        assert_eq!(r.len(), 2);
        assert!(r[1].is_err());
        assert!(fields(&[1, 1]).any(|f| f.is_err()));
    }
}
