//! Checks of an MCAP record's declared lengths before the `mcap` crate parses it, and
//! bounded chunk decompression.
//!
//! `mcap` 0.26 reserves memory for a string's declared length (a `u32`, up to 4 GiB) before
//! checking that the bytes are there, and slices an attachment's body without checking that
//! its CRC fits. So every record is walked here first: each length-prefixed field (strings,
//! byte arrays, maps with a byte length) must fit in what remains of its record (or map). A
//! chunk is decompressed here, not by `mcap`, into a buffer that grows only with real output,
//! up to [`CHUNK_LIMIT`]; its records are framed, checked and then parsed one by one.
use mcap::records::{op, ChunkHeader};
use std::borrow::Cow;
use std::fmt;
use std::io::Read;

/// Largest uncompressed chunk accepted (our writer closes chunks at 4 MiB).
pub(crate) const CHUNK_LIMIT: u64 = 1 << 28;

/// A field of a record that declares more bytes than its record holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct BadLength {
    /// Which field (record kind and field name).
    pub what: &'static str,
    /// The bytes it needs.
    pub declared: u64,
    /// The bytes left in the record (or map) at that point.
    pub available: usize,
}

impl fmt::Display for BadLength {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} declares {} bytes but only {} remain",
            self.what, self.declared, self.available
        )
    }
}

/// The unread part of a record.
struct Fields<'a>(&'a [u8]);

impl<'a> Fields<'a> {
    fn take(&mut self, n: u64, what: &'static str) -> Result<&'a [u8], BadLength> {
        let bad = BadLength {
            what,
            declared: n,
            available: self.0.len(),
        };
        let n = usize::try_from(n).map_err(|_| bad.clone())?;
        if n > self.0.len() {
            return Err(bad);
        }
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        Ok(head)
    }
    fn fixed(&mut self, n: u64, what: &'static str) -> Result<(), BadLength> {
        self.take(n, what).map(|_| ())
    }
    fn prefix32(&mut self, what: &'static str) -> Result<u64, BadLength> {
        let b = self.take(4, what)?;
        Ok(u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])))
    }
    /// A `u32`-prefixed string or byte array.
    fn bytes32(&mut self, what: &'static str) -> Result<&'a [u8], BadLength> {
        let n = self.prefix32(what)?;
        self.take(n, what)
    }
    /// A `u64`-prefixed byte array.
    fn bytes64(&mut self, what: &'static str) -> Result<(), BadLength> {
        let b = self.take(8, what)?;
        let mut n = [0u8; 8];
        n.copy_from_slice(b);
        self.fixed(u64::from_le_bytes(n), what)
    }
    /// A map: its `u32` byte length, then entries that must lie inside it.
    fn map(
        &mut self,
        what: &'static str,
        entry: impl Fn(&mut Fields<'a>) -> Result<(), BadLength>,
    ) -> Result<(), BadLength> {
        let mut inner = Fields(self.bytes32(what)?);
        while !inner.0.is_empty() {
            entry(&mut inner)?;
        }
        Ok(())
    }
}

fn string_pair<'a>(what: &'static str) -> impl Fn(&mut Fields<'a>) -> Result<(), BadLength> {
    move |f| {
        f.bytes32(what)?;
        f.bytes32(what).map(|_| ())
    }
}

fn fixed_entry<'a>(
    n: u64,
    what: &'static str,
) -> impl Fn(&mut Fields<'a>) -> Result<(), BadLength> {
    move |f| f.fixed(n, what)
}

/// Checks every declared length of a record body (after opcode and record length) against
/// the bytes that follow it, for each record kind whose `mcap` parser allocates from or slices
/// by a declared length. Fixed-size fields are checked too; trailing bytes are allowed (the
/// spec lets records grow). Unknown opcodes pass.
pub(crate) fn check_record(opcode: u8, body: &[u8]) -> Result<(), BadLength> {
    let mut f = Fields(body);
    match opcode {
        op::HEADER => {
            f.bytes32("header profile")?;
            f.bytes32("header library")?;
        }
        op::SCHEMA => {
            f.fixed(2, "schema id")?;
            f.bytes32("schema name")?;
            f.bytes32("schema encoding")?;
            f.bytes32("schema data")?;
        }
        op::CHANNEL => {
            f.fixed(4, "channel ids")?;
            f.bytes32("channel topic")?;
            f.bytes32("channel message encoding")?;
            f.map("channel metadata", string_pair("channel metadata entry"))?;
        }
        op::CHUNK => {
            f.fixed(28, "chunk times, size and crc")?;
            f.bytes32("chunk compression")?;
            f.bytes64("chunk records")?;
        }
        op::MESSAGE_INDEX => {
            f.fixed(2, "message index channel id")?;
            f.map(
                "message index entries",
                fixed_entry(16, "message index entry"),
            )?;
        }
        op::CHUNK_INDEX => {
            f.fixed(32, "chunk index times and offsets")?;
            f.map(
                "chunk index message index offsets",
                fixed_entry(10, "chunk index offset entry"),
            )?;
            f.fixed(8, "chunk index message index length")?;
            f.bytes32("chunk index compression")?;
            f.fixed(16, "chunk index sizes")?;
        }
        op::ATTACHMENT => {
            f.fixed(16, "attachment times")?;
            f.bytes32("attachment name")?;
            f.bytes32("attachment media type")?;
            f.bytes64("attachment data")?;
            f.fixed(4, "attachment crc")?;
        }
        op::ATTACHMENT_INDEX => {
            f.fixed(40, "attachment index offsets, times and size")?;
            f.bytes32("attachment index name")?;
            f.bytes32("attachment index media type")?;
        }
        op::STATISTICS => {
            f.fixed(42, "statistics counts and times")?;
            f.map(
                "statistics channel message counts",
                fixed_entry(10, "statistics count entry"),
            )?;
        }
        op::METADATA => {
            f.bytes32("metadata name")?;
            f.map("metadata map", string_pair("metadata entry"))?;
        }
        op::METADATA_INDEX => {
            f.fixed(16, "metadata index offset and length")?;
            f.bytes32("metadata index name")?;
        }
        _ => {}
    }
    Ok(())
}

/// Decompresses a chunk's records (checking size and CRC) without allocating from its
/// declared uncompressed size: refused above [`CHUNK_LIMIT`], and the output buffer grows with
/// the bytes the decoder really produces.
pub(crate) fn decode_chunk<'a>(
    header: &ChunkHeader,
    data: &'a [u8],
) -> Result<Cow<'a, [u8]>, String> {
    let size = header.uncompressed_size;
    if size > CHUNK_LIMIT {
        return Err(format!(
            "declares {size} uncompressed bytes, more than the {CHUNK_LIMIT} accepted"
        ));
    }
    let out: Cow<'a, [u8]> = match header.compression.as_str() {
        "" => Cow::Borrowed(data),
        "zstd" => {
            let d =
                zstd::stream::read::Decoder::with_buffer(data).map_err(|e| format!("zstd: {e}"))?;
            Cow::Owned(read_bounded(d, size).map_err(|e| format!("zstd: {e}"))?)
        }
        "lz4" => Cow::Owned(lz4_frames(data, size).map_err(|e| format!("lz4: {e}"))?),
        other => return Err(format!("unsupported compression {other:?}")),
    };
    if out.len() as u64 != size {
        return Err(format!(
            "records are {} bytes, the header says {size}",
            out.len()
        ));
    }
    let crc = crc32fast::hash(&out);
    if header.uncompressed_crc != 0 && crc != header.uncompressed_crc {
        return Err(format!(
            "CRC mismatch: saved {:#010x}, calculated {crc:#010x}",
            header.uncompressed_crc
        ));
    }
    Ok(out)
}

/// Reads at most `limit` bytes, growing the buffer only as output arrives.
fn read_bounded(r: impl Read, limit: u64) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::new();
    r.take(limit).read_to_end(&mut out)?;
    Ok(out)
}

/// Decodes consecutive lz4 frames until `limit` bytes or the input ends.
fn lz4_frames(mut data: &[u8], limit: u64) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::new();
    while !data.is_empty() && (out.len() as u64) < limit {
        let before = data.len();
        let mut d = lz4::Decoder::new(data)?;
        (&mut d)
            .take(limit - out.len() as u64)
            .read_to_end(&mut out)?;
        let (rest, done) = d.finish();
        done?;
        data = rest;
        if data.len() == before {
            break;
        }
    }
    Ok(out)
}

/// One record framed inside a chunk's decompressed records: its opcode and body.
pub(crate) type Framed<'a> = (u8, &'a [u8]);

/// Splits decompressed chunk records into (opcode, body), checking each record length
/// against the bytes left and each body with [`check_record`].
pub(crate) fn chunk_records(mut rest: &[u8]) -> impl Iterator<Item = Result<Framed<'_>, String>> {
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        let mut f = Fields(rest);
        let framed = (|| {
            let head = f
                .take(9, "record opcode and length")
                .map_err(|e| e.to_string())?;
            let opcode = head[0];
            let mut n = [0u8; 8];
            n.copy_from_slice(&head[1..9]);
            let body = f
                .take(u64::from_le_bytes(n), "record")
                .map_err(|e| format!("record with opcode {opcode:#04x}: {e}"))?;
            check_record(opcode, body)
                .map_err(|e| format!("record with opcode {opcode:#04x}: {e}"))?;
            Ok((opcode, body))
        })();
        rest = if framed.is_ok() { f.0 } else { &[] };
        Some(framed)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &[u8]) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s);
        v
    }

    fn channel(topic_len: Option<u32>) -> Vec<u8> {
        let mut b = vec![1, 0, 0, 0];
        match topic_len {
            None => b.extend(string(b"/t")),
            Some(n) => {
                b.extend(n.to_le_bytes());
                b.extend(b"/t");
            }
        }
        b.extend(string(b"json"));
        let mut map = string(b"k");
        map.extend(string(b"v"));
        b.extend(string(&map));
        b
    }

    #[test]
    fn a_valid_channel_passes_and_parses() {
        let body = channel(None);
        assert_eq!(check_record(op::CHANNEL, &body), Ok(()));
        // the mcap crate agrees the record is well formed
        assert!(mcap::parse_record(op::CHANNEL, &body).is_ok());
    }

    #[test]
    fn a_huge_topic_length_is_refused() {
        let body = channel(Some(0xFFFF_FFF0));
        let e = check_record(op::CHANNEL, &body).unwrap_err();
        assert_eq!(e.what, "channel topic");
        assert_eq!(e.declared, 0xFFFF_FFF0);
        assert_eq!(e.available, body.len() - 8);
    }

    #[test]
    fn every_cut_of_a_valid_channel_is_refused() {
        let body = channel(None);
        for cut in 0..body.len() {
            assert!(
                check_record(op::CHANNEL, &body[..cut]).is_err(),
                "cut {cut}"
            );
        }
    }

    #[test]
    fn map_entries_must_stay_inside_the_map() {
        // a metadata map of 5 bytes whose first key declares 6
        let mut body = vec![1, 0, 0, 0];
        body.extend(string(b"/t"));
        body.extend(string(b"json"));
        body.extend(5u32.to_le_bytes());
        body.extend(6u32.to_le_bytes());
        body.extend(b"abcdefgh");
        assert!(check_record(op::CHANNEL, &body).is_err());
    }

    #[test]
    fn an_attachment_without_room_for_its_crc_is_refused() {
        let mut body = vec![0u8; 16];
        body.extend(string(b"a"));
        body.extend(string(b"b"));
        body.extend(2u64.to_le_bytes());
        body.extend(b"xy");
        assert_eq!(
            check_record(op::ATTACHMENT, &body).unwrap_err().what,
            "attachment crc"
        );
        body.extend(0u32.to_le_bytes());
        assert_eq!(check_record(op::ATTACHMENT, &body), Ok(()));
        assert!(mcap::parse_record(op::ATTACHMENT, &body).is_ok());
    }

    #[test]
    fn an_oversized_chunk_is_refused_before_decoding() {
        let header = ChunkHeader {
            message_start_time: 0,
            message_end_time: 0,
            uncompressed_size: 1 << 40,
            uncompressed_crc: 0,
            compression: "zstd".into(),
            compressed_size: 4,
        };
        assert!(decode_chunk(&header, b"\x28\xb5\x2f\xfd").is_err());
    }

    #[test]
    fn chunk_records_refuse_a_length_past_the_end() {
        let mut recs = vec![op::DATA_END];
        recs.extend(u64::MAX.to_le_bytes());
        recs.extend([0u8; 4]);
        let got: Vec<_> = chunk_records(&recs).collect();
        assert_eq!(got.len(), 1);
        assert!(got[0].is_err());
    }
}
