//! The streaming parser (framer + interpretation) and readers over `std::io::Read`.
use crate::field::MipField;
use crate::packet::Framer;
use crate::record::{decode_packet, MipPacket, MipRecord};
use lidarnav_core::SkipStats;
use std::collections::BTreeMap;
use std::io::Read;

/// Streaming MIP parser: push bytes as serial reads arrive ([`MipParser::push`]), take packets
/// out ([`MipParser::next_packet`]), call [`MipParser::finish`] at the end of the stream.
///
/// Framing and resynchronisation are those of [`Framer`] (byte-wise resync after a bad
/// checksum, `"bad_checksum"`, or when the fields do not tile the payload, `"bad_fields"`).
/// A modelled field of the wrong length is left out as `"bad_field_length"`. Fields not
/// modelled are kept raw and counted by `(descriptor set, descriptor)` in
/// [`MipParser::raw_fields`].
#[derive(Debug, Default)]
pub struct MipParser {
    framer: Framer,
    skips: SkipStats,
    raw: BTreeMap<(u8, u8), u64>,
}

impl MipParser {
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends bytes read from the stream.
    pub fn push(&mut self, bytes: &[u8]) {
        self.framer.push(bytes);
    }

    /// Marks the end of the stream.
    pub fn finish(&mut self) {
        self.framer.finish();
    }

    /// The next packet, or `None` when more bytes are needed.
    pub fn next_packet(&mut self) -> Option<MipPacket> {
        loop {
            let p = self.framer.next_packet()?;
            match decode_packet(&p, &mut self.skips) {
                Ok(m) => {
                    let extra: &[MipField] = match &m.record {
                        MipRecord::Imu(s) => &s.extra,
                        MipRecord::Attitude(s) => &s.extra,
                        MipRecord::Other { fields, .. } => fields,
                    };
                    for f in extra {
                        if let MipField::Raw { descriptor, .. } = f {
                            *self.raw.entry((m.descriptor_set, *descriptor)).or_insert(0) += 1;
                        }
                    }
                    return Some(m);
                }
                Err(e) => self.skips.record(
                    "bad_fields",
                    p.offset,
                    format!("descriptor set 0x{:02x}: {e}", p.descriptor_set),
                ),
            }
        }
    }

    /// Pushes `bytes` and returns every packet that completes.
    pub fn push_and_collect(&mut self, bytes: &[u8]) -> Vec<MipPacket> {
        self.push(bytes);
        std::iter::from_fn(|| self.next_packet()).collect()
    }

    /// All skips: the framer's (`garbage`, `garbage_bytes`, `bad_checksum`, `bad_fields`,
    /// `truncated`) and `bad_field_length`.
    pub fn skips(&self) -> SkipStats {
        let mut s = self.framer.skips().clone();
        s.merge(&self.skips);
        s
    }

    /// Fields kept raw, by `(descriptor set, descriptor)`.
    pub fn raw_fields(&self) -> &BTreeMap<(u8, u8), u64> {
        &self.raw
    }

    /// Packets with a good checksum so far.
    pub fn packets(&self) -> u64 {
        self.framer.packets()
    }
}

/// Iterates over the packets of a byte stream (a file, a serial port, …), reading in chunks.
///
/// Yields `Err` only for I/O errors (after which it ends); bad input is counted in
/// [`MipReader::skips`]. `Interrupted` and `TimedOut` reads (serial ports) are retried.
pub struct MipReader<R> {
    inner: R,
    parser: MipParser,
    chunk: Vec<u8>,
    done: bool,
}

impl<R: Read> MipReader<R> {
    pub fn new(inner: R) -> Self {
        MipReader {
            inner,
            parser: MipParser::new(),
            chunk: vec![0; 4096],
            done: false,
        }
    }
    pub fn parser(&self) -> &MipParser {
        &self.parser
    }
    pub fn skips(&self) -> SkipStats {
        self.parser.skips()
    }
}

impl<R: Read> Iterator for MipReader<R> {
    type Item = std::io::Result<MipPacket>;
    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(m) = self.parser.next_packet() {
                return Some(Ok(m));
            }
            if self.done {
                return None;
            }
            match self.inner.read(&mut self.chunk) {
                Ok(0) => {
                    self.done = true;
                    self.parser.finish();
                }
                Ok(n) => {
                    let (c, p) = (&self.chunk, &mut self.parser);
                    p.push(&c[..n]);
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::Interrupted | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
    }
}

/// Serial port access (feature `serial`).
#[cfg(feature = "serial")]
pub mod serial {
    use super::MipReader;

    /// Opens `path` (e.g. `/dev/ttyACM0`) at `baud` (3DM-GX4-45 default 115 200), 8N1, with a
    /// 100 ms read timeout, and wraps it in a [`MipReader`].
    pub fn open(
        path: &str,
        baud: u32,
    ) -> Result<MipReader<Box<dyn serialport::SerialPort>>, serialport::Error> {
        let port = serialport::new(path, baud)
            .timeout(std::time::Duration::from_millis(100))
            .open()?;
        Ok(MipReader::new(port))
    }
}
