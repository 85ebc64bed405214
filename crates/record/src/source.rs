//! [`Source`]: one stream of [`RawMessage`]s from a recording, a capture or a raw serial log.
use crate::detect::{detect, Detection, SourceKind};
use crate::{Loss, McapReader, RawMessage, RecordError, Result, Stream};
use lidarnav_core::{HostTime, SkipStats};
use lidarnav_velodyne::pcap::PcapReader;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

/// Facts about a source.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SourceInfo {
    pub kind: SourceKind,
    /// Whether `log_time` is a real host receive time (MCAP recordings) or capture time
    /// (pcap). Raw serial logs (`.sbp`, `.bin`, `.mip`) have no time stamps at all: their
    /// messages carry `HostTime(0)`, and time must come from the sensor's own time fields
    /// (SBP GPS time, MIP GPS timestamp) — the sync stage must not treat 0 as a host time.
    pub host_times: bool,
}

/// A stream of raw messages in log-time order (file order for raw serial logs).
pub trait Source: Iterator<Item = Result<RawMessage>> {
    fn info(&self) -> SourceInfo;
    /// What was skipped so far.
    fn skipped(&self) -> SkipStats;
    /// Where and why the input ended early, if it did (known once the iteration ended).
    fn loss(&self) -> Option<Loss>;
}

impl<R: Read> Source for McapReader<R> {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            kind: SourceKind::Mcap,
            host_times: true,
        }
    }
    fn skipped(&self) -> SkipStats {
        self.report().skipped.clone()
    }
    fn loss(&self) -> Option<Loss> {
        self.report().loss.clone()
    }
}

/// A raw serial log read in blocks: each message is up to `block` bytes of the file, in order
/// (split and joined like serial reads), with `log_time` `HostTime(0)`.
pub struct RawFileSource<R: Read> {
    r: R,
    stream: Stream,
    kind: SourceKind,
    block: usize,
    offset: u64,
    done: bool,
}

impl<R: Read> RawFileSource<R> {
    /// Reads `r` as the serial bytes of `stream` in blocks of `block` bytes (at least 1).
    pub fn new(r: R, stream: Stream, kind: SourceKind, block: usize) -> Self {
        RawFileSource {
            r,
            stream,
            kind,
            block: block.max(1),
            offset: 0,
            done: false,
        }
    }
    /// Bytes read so far.
    pub fn offset(&self) -> u64 {
        self.offset
    }
}

impl<R: Read> Iterator for RawFileSource<R> {
    type Item = Result<RawMessage>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let mut buf = vec![0u8; self.block];
        let mut got = 0;
        while got < buf.len() {
            match self.r.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(k) => got += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    self.done = true;
                    return Some(Err(RecordError::io(
                        format!("reading the serial log at byte {}", self.offset),
                        e,
                    )));
                }
            }
        }
        if got == 0 {
            self.done = true;
            return None;
        }
        buf.truncate(got);
        self.offset += got as u64;
        Some(Ok(RawMessage {
            stream: self.stream.clone(),
            log_time: HostTime(0),
            data: buf,
        }))
    }
}

impl<R: Read> Source for RawFileSource<R> {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            kind: self.kind,
            host_times: false,
        }
    }
    fn skipped(&self) -> SkipStats {
        SkipStats::new()
    }
    fn loss(&self) -> Option<Loss> {
        None
    }
}

/// A pcap / pcapng capture: every UDP datagram, its stream chosen by destination port
/// ([`Stream::from_udp_port`]), `log_time` = the capture time stamp.
struct PcapSource {
    reader: PcapReader<'static>,
    loss: Option<Loss>,
}

impl Iterator for PcapSource {
    type Item = Result<RawMessage>;
    fn next(&mut self) -> Option<Self::Item> {
        match self.reader.next_datagram()? {
            Ok(d) => Some(Ok(RawMessage {
                stream: Stream::from_udp_port(d.dst_port),
                log_time: d.time,
                data: d.payload,
            })),
            Err(lidarnav_velodyne::pcap::PcapError::Truncated { offset }) => {
                // like a cut MCAP file: everything before is delivered, the loss reported
                self.loss = Some(Loss {
                    complete_bytes: offset,
                    lost_bytes: 0,
                    reason: format!("the capture ends inside the record at byte {offset}"),
                });
                None
            }
            Err(e) => Some(Err(e.into())),
        }
    }
}

impl Source for PcapSource {
    fn info(&self) -> SourceInfo {
        SourceInfo {
            kind: SourceKind::Pcap,
            host_times: true,
        }
    }
    fn skipped(&self) -> SkipStats {
        self.reader.skip_stats().clone()
    }
    fn loss(&self) -> Option<Loss> {
        self.loss.clone()
    }
}

/// Serial log block size: what one read of a 115 200 Bd port typically returns is far
/// smaller; 4 KiB keeps the message count low without mattering to stream decoders.
const SERIAL_BLOCK: usize = 4096;

/// Opens a recording, capture or raw serial log, recognised by its content (see
/// [`crate::detect`]): MCAP and pcap / pcapng by their magic bytes, raw SBP and MIP serial
/// logs by which framing finds checksummed frames at the start; the extension (`.mcap`,
/// `.pcap` / `.pcapng`, `.sbp`, `.bin` / `.mip`) decides only when the content says nothing.
pub fn open_source(path: impl AsRef<Path>) -> Result<Box<dyn Source>> {
    open_source_as(path, None).map(|(s, _)| s)
}

/// [`open_source`] with a forced format (`--format`), also returning how the format was
/// decided (say [`Detection::notes`] to the user).
pub fn open_source_as(
    path: impl AsRef<Path>,
    format: Option<SourceKind>,
) -> Result<(Box<dyn Source>, Detection)> {
    let path = path.as_ref();
    let detection = detect(path, format)?;
    let open = || {
        File::open(path)
            .map(|f| BufReader::with_capacity(1 << 16, f))
            .map_err(|e| RecordError::io("opening the file", e).at(path))
    };
    let source: Box<dyn Source> = match detection.kind {
        SourceKind::Mcap => Box::new(McapReader::new(open()?).map_err(|e| e.at(path))?),
        SourceKind::Pcap => Box::new(PcapSource {
            reader: PcapReader::new(open()?).map_err(|e| RecordError::from(e).at(path))?,
            loss: None,
        }),
        SourceKind::SbpLog => Box::new(RawFileSource::new(
            open()?,
            Stream::Sbp,
            SourceKind::SbpLog,
            SERIAL_BLOCK,
        )),
        SourceKind::MipLog => Box::new(RawFileSource::new(
            open()?,
            Stream::Mip,
            SourceKind::MipLog,
            SERIAL_BLOCK,
        )),
    };
    Ok((source, detection))
}
