//! The streaming parser (framer + interpretation) and readers over `std::io::Read`.
use crate::frame::Framer;
use crate::record::{decode_payload, SbpRecord};
use lidarnav_core::SkipStats;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Read;

/// One SBP frame with a good CRC, interpreted.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SbpMessage {
    /// Byte offset of the frame's preamble in the stream.
    pub offset: u64,
    pub msg_type: u16,
    pub sender: u16,
    pub crc: u16,
    pub record: SbpRecord,
}

/// Streaming SBP parser: push bytes as they arrive ([`SbpParser::push`]), take messages out
/// ([`SbpParser::next_message`]), call [`SbpParser::finish`] at the end of the stream.
///
/// Framing and resynchronisation are those of [`Framer`] (byte-wise resync after a bad CRC).
/// A frame with a good CRC whose payload has the wrong length for an interpreted message type
/// is skipped as `"bad_payload"`. Message types that are not interpreted are returned as
/// [`SbpRecord::Other`] and counted by type in [`SbpParser::passed_through`].
#[derive(Debug, Default)]
pub struct SbpParser {
    framer: Framer,
    skips: SkipStats,
    passed: BTreeMap<u16, u64>,
}

impl SbpParser {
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

    /// The next message, or `None` when more bytes are needed.
    pub fn next_message(&mut self) -> Option<SbpMessage> {
        loop {
            let f = self.framer.next_frame()?;
            let (offset, msg_type, sender, crc) = (f.offset, f.msg_type, f.sender, f.crc);
            match decode_payload(msg_type, sender, f.payload) {
                Ok(record) => {
                    if let SbpRecord::Other { .. } = record {
                        *self.passed.entry(msg_type).or_insert(0) += 1;
                    }
                    return Some(SbpMessage {
                        offset,
                        msg_type,
                        sender,
                        crc,
                        record,
                    });
                }
                Err(e) => self.skips.record("bad_payload", offset, e.to_string()),
            }
        }
    }

    /// Pushes `bytes` and returns every message that completes.
    pub fn push_and_collect(&mut self, bytes: &[u8]) -> Vec<SbpMessage> {
        self.push(bytes);
        std::iter::from_fn(|| self.next_message()).collect()
    }

    /// All skips: the framer's (`garbage`, `garbage_bytes`, `bad_crc`, `bad_type`, `truncated`) and
    /// `bad_payload`.
    pub fn skips(&self) -> SkipStats {
        let mut s = self.framer.skips().clone();
        s.merge(&self.skips);
        s
    }

    /// How many messages of each type not interpreted were passed through.
    pub fn passed_through(&self) -> &BTreeMap<u16, u64> {
        &self.passed
    }

    /// Frames with a good CRC so far (interpreted, passed through or bad payload).
    pub fn frames(&self) -> u64 {
        self.framer.frames()
    }
}

/// Iterates over the messages of a byte stream (a file, a serial port, …), reading in chunks.
///
/// Yields `Err` only for I/O errors (after which it ends); bad input is counted in
/// [`SbpReader::skips`]. `Interrupted` reads are retried; a `TimedOut` read (serial ports)
/// just means "nothing yet" and is retried too.
pub struct SbpReader<R> {
    inner: R,
    parser: SbpParser,
    chunk: Vec<u8>,
    done: bool,
}

impl<R: Read> SbpReader<R> {
    pub fn new(inner: R) -> Self {
        SbpReader {
            inner,
            parser: SbpParser::new(),
            chunk: vec![0; 4096],
            done: false,
        }
    }
    pub fn parser(&self) -> &SbpParser {
        &self.parser
    }
    pub fn skips(&self) -> SkipStats {
        self.parser.skips()
    }
}

impl<R: Read> Iterator for SbpReader<R> {
    type Item = std::io::Result<SbpMessage>;
    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(m) = self.parser.next_message() {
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
    use super::SbpReader;

    /// Opens `path` (e.g. `/dev/ttyUSB0`) at `baud` (Piksi default 115 200), 8N1, with a 100 ms
    /// read timeout, and wraps it in an [`SbpReader`].
    pub fn open(
        path: &str,
        baud: u32,
    ) -> Result<SbpReader<Box<dyn serialport::SerialPort>>, serialport::Error> {
        let port = serialport::new(path, baud)
            .timeout(std::time::Duration::from_millis(100))
            .open()?;
        Ok(SbpReader::new(port))
    }
}
