//! [`McapReader`]: MCAP files as any tool writes them, in log-time order, tolerant of cut
//! files.
use crate::validate;
use crate::{RawMessage, RecordError, Result, Stream, JSON_ENCODING, RAW_ENCODING};
use lidarnav_core::{HostTime, SkipStats};
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use serde::de::DeserializeOwned;
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap, VecDeque};
use std::io::Read;
use std::path::Path;
use std::sync::Arc;

/// MCAP's magic bytes, at the start and the end of a file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Largest read handed to the decoder at once: a corrupt length never allocates more than
/// the bytes that really follow.
const READ_SIZE: usize = 1 << 20;
/// Largest record (a chunk, usually) accepted.
const RECORD_LIMIT: usize = 1 << 28;
/// Messages held back to restore log-time order across unchunked messages.
const REORDER_WINDOW: usize = 10_000;

/// A channel of the file, with its schema if it has one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    /// Schema name, encoding and data; `None` for schemaless channels (schema id 0).
    pub schema: Option<(String, String, Vec<u8>)>,
}

impl ChannelInfo {
    /// Whether this is a raw channel (`application/octet-stream`).
    pub fn is_raw(&self) -> bool {
        self.message_encoding == RAW_ENCODING
    }
}

/// One message of any channel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct McapMessage {
    pub channel: Arc<ChannelInfo>,
    pub sequence: u32,
    pub log_time: HostTime,
    pub publish_time: HostTime,
    pub data: Vec<u8>,
}

impl McapMessage {
    /// The stream of the channel's topic.
    pub fn stream(&self) -> Stream {
        Stream::from_topic(&self.channel.topic)
    }
    /// Decodes a JSON message.
    pub fn json<T: DeserializeOwned>(&self) -> Result<T> {
        serde_json::from_slice(&self.data).map_err(|source| RecordError::JsonDecode {
            topic: self.channel.topic.clone(),
            log_time: self.log_time,
            source,
        })
    }
    /// Whether the message is on a JSON channel.
    pub fn is_json(&self) -> bool {
        self.channel.message_encoding == JSON_ENCODING
    }
}

/// Where reading stopped before the end of a complete file, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Loss {
    /// Bytes of the file that were read as complete records (everything before this offset
    /// was delivered).
    pub complete_bytes: u64,
    /// Bytes of the file (read so far) after that offset that could not be used.
    pub lost_bytes: u64,
    pub reason: String,
}

/// What reading a file found.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ReadReport {
    /// Messages delivered (all channels).
    pub messages: u64,
    pub chunks: u64,
    /// The file ended with a footer and the closing magic (and nothing was lost).
    pub complete: bool,
    /// The file had a summary section (its data end record was followed by summary records).
    pub saw_data_end: bool,
    /// Set when the file ends early or is corrupt from some point on.
    pub loss: Option<Loss>,
    /// Messages delivered with a log time earlier than one delivered before them (only when a
    /// file's chunks overlap in time beyond what the reader can reorder).
    pub out_of_order: u64,
    /// Skipped parts: `bad_chunk` (CRC mismatch or undecodable chunk), `unknown_channel`.
    pub skipped: SkipStats,
}

struct Pending {
    t: u64,
    n: u64,
    msg: McapMessage,
}
impl PartialEq for Pending {
    fn eq(&self, o: &Self) -> bool {
        (self.t, self.n) == (o.t, o.n)
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Pending {
    // reversed: BinaryHeap is a max-heap, we pop the earliest
    fn cmp(&self, o: &Self) -> Ordering {
        (o.t, o.n).cmp(&(self.t, self.n))
    }
}

/// Reads an MCAP file (chunked or not, zstd / lz4 / uncompressed, with or without summary)
/// front to back with constant memory, delivering messages in log-time order.
///
/// Chunks are decoded whole and their CRC checked before any of their messages is delivered.
/// Order: each chunk's messages are sorted; a message is held back until a chunk starting
/// later in time arrives (files whose chunks are in time order, as every live writer makes
/// them, come out exactly sorted); unchunked messages are reordered within a window of
/// 10 000. A file cut anywhere (or corrupt from some point on) is read up to its last complete
/// record; the loss is in [`McapReader::report`], not an error.
///
/// As an [`Iterator`] it yields the raw channels' messages as [`RawMessage`]s (JSON and other
/// channels are passed over); [`McapReader::next_message`] yields every channel's.
pub struct McapReader<R: Read> {
    r: R,
    lr: LinearReader,
    fed: u64,
    complete_bytes: u64,
    schemas: HashMap<u16, (String, String, Vec<u8>)>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
    heap: BinaryHeap<Pending>,
    ready: VecDeque<McapMessage>,
    arrivals: u64,
    last_out: Option<u64>,
    done_reading: bool,
    io_error: Option<RecordError>,
    report: ReadReport,
}

impl McapReader<std::io::BufReader<std::fs::File>> {
    /// Opens a file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let f = std::fs::File::open(path)
            .map_err(|e| RecordError::io("opening the recording", e).at(path))?;
        McapReader::new(std::io::BufReader::with_capacity(1 << 16, f)).map_err(|e| e.at(path))
    }
}

impl<R: Read> McapReader<R> {
    /// Starts reading; fails only if the input does not start like an MCAP file (an input
    /// that is a cut-off magic, even empty, is a truncated file: no messages, a loss).
    pub fn new(mut r: R) -> Result<Self> {
        let mut magic = [0u8; 8];
        let mut got = 0;
        while got < 8 {
            match r.read(&mut magic[got..]) {
                Ok(0) => break,
                Ok(k) => got += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(RecordError::io("reading the MCAP magic", e)),
            }
        }
        if magic[..got] != MAGIC[..got] {
            return Err(RecordError::NotMcap(format!(
                "starts with {:02x?}, not the MCAP magic",
                &magic[..got]
            )));
        }
        let lr = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_skip_start_magic(true)
                .with_emit_chunks(true)
                .with_record_length_limit(RECORD_LIMIT),
        );
        let mut me = McapReader {
            r,
            lr,
            fed: got as u64,
            complete_bytes: got as u64,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            heap: BinaryHeap::new(),
            ready: VecDeque::new(),
            arrivals: 0,
            last_out: None,
            done_reading: false,
            io_error: None,
            report: ReadReport::default(),
        };
        if got < 8 {
            me.stop(format!(
                "the file ends inside the MCAP magic ({got} of 8 bytes)"
            ));
        }
        Ok(me)
    }

    /// What was read so far (complete after the iteration ended).
    pub fn report(&self) -> &ReadReport {
        &self.report
    }

    /// The channels seen so far.
    pub fn channels(&self) -> impl Iterator<Item = &Arc<ChannelInfo>> {
        self.channels.values()
    }

    /// The next message of any channel, in log-time order; `None` at the end (see
    /// [`McapReader::report`] for a loss). An I/O error is returned once, then the reader ends.
    pub fn next_message(&mut self) -> Option<Result<McapMessage>> {
        loop {
            if let Some(m) = self.ready.pop_front() {
                self.report.messages += 1;
                return Some(Ok(m));
            }
            if let Some(e) = self.io_error.take() {
                return Some(Err(e));
            }
            if self.done_reading {
                if self.heap.is_empty() {
                    return None;
                }
                self.release(u64::MAX, 0);
                continue;
            }
            self.step();
        }
    }

    /// Moves pending messages earlier than `before` (and any beyond `keep` held) to `ready`.
    fn release(&mut self, before: u64, keep: usize) {
        while let Some(top) = self.heap.peek() {
            if top.t >= before && self.heap.len() <= keep {
                break;
            }
            let Some(p) = self.heap.pop() else { break };
            if self.last_out.is_some_and(|l| p.t < l) {
                self.report.out_of_order += 1;
            }
            self.last_out = Some(self.last_out.map_or(p.t, |l| l.max(p.t)));
            self.ready.push_back(p.msg);
        }
    }

    fn stop(&mut self, reason: String) {
        self.done_reading = true;
        if !self.report.complete {
            self.report.loss = Some(Loss {
                complete_bytes: self.complete_bytes,
                lost_bytes: self.fed.saturating_sub(self.complete_bytes),
                reason,
            });
        }
    }

    fn push(&mut self, msg: McapMessage) {
        let t = msg.log_time.as_nanos() as u64;
        self.heap.push(Pending {
            t,
            n: self.arrivals,
            msg,
        });
        self.arrivals += 1;
    }

    fn message(
        &mut self,
        header: mcap::records::MessageHeader,
        data: &[u8],
    ) -> Option<McapMessage> {
        let Some(channel) = self.channels.get(&header.channel_id) else {
            self.report.skipped.record(
                "unknown_channel",
                self.complete_bytes,
                format!(
                    "message on channel {} that was never defined",
                    header.channel_id
                ),
            );
            return None;
        };
        Some(McapMessage {
            channel: channel.clone(),
            sequence: header.sequence,
            log_time: HostTime(header.log_time.min(i64::MAX as u64) as i64),
            publish_time: HostTime(header.publish_time.min(i64::MAX as u64) as i64),
            data: data.to_vec(),
        })
    }

    fn define(&mut self, rec: &Record<'_>) {
        match rec {
            Record::Schema { header, data } => {
                self.schemas.insert(
                    header.id,
                    (header.name.clone(), header.encoding.clone(), data.to_vec()),
                );
            }
            Record::Channel(c) => {
                let schema = if c.schema_id == 0 {
                    None
                } else {
                    self.schemas.get(&c.schema_id).cloned()
                };
                self.channels.entry(c.id).or_insert_with(|| {
                    Arc::new(ChannelInfo {
                        id: c.id,
                        topic: c.topic.clone(),
                        message_encoding: c.message_encoding.clone(),
                        schema,
                    })
                });
            }
            _ => {}
        }
    }

    /// Advances the decoder by one event.
    fn step(&mut self) {
        let ev = match self.lr.next_event() {
            None => {
                // the decoder ends only after the closing magic
                self.report.complete = true;
                self.done_reading = true;
                return;
            }
            Some(Err(e)) => {
                let reason = match e {
                    mcap::McapError::UnexpectedEof => "the file ends inside a record".to_string(),
                    e => format!("corrupt from here on: {e}"),
                };
                self.stop(reason);
                return;
            }
            Some(Ok(ev)) => ev,
        };
        match ev {
            LinearReadEvent::ReadRequest(n) => {
                let buf = self.lr.insert(n.clamp(1, READ_SIZE));
                let k = loop {
                    match self.r.read(buf) {
                        Ok(k) => break k,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(e) => {
                            self.io_error = Some(RecordError::io("reading the recording", e));
                            self.stop("read error".into());
                            return;
                        }
                    }
                };
                self.fed += k as u64;
                self.lr.notify_read(k);
            }
            LinearReadEvent::Record { data, opcode } => {
                let len = data.len() as u64;
                // the mcap crate allocates from declared lengths: check them first
                if let Err(e) = validate::check_record(opcode, data) {
                    self.stop(format!("record with opcode {opcode:#04x} is corrupt: {e}"));
                    return;
                }
                let rec = match mcap::parse_record(opcode, data) {
                    Ok(r) => r.into_owned(),
                    Err(e) => {
                        self.stop(format!("record with opcode {opcode:#04x} is corrupt: {e}"));
                        return;
                    }
                };
                self.complete_bytes += 9 + len;
                self.record(rec);
            }
        }
    }

    fn record(&mut self, rec: Record<'static>) {
        match rec {
            Record::Schema { .. } | Record::Channel(_) => self.define(&rec),
            Record::Message { header, data } => {
                if let Some(m) = self.message(header, &data) {
                    self.push(m);
                }
                self.release(0, REORDER_WINDOW);
            }
            Record::Chunk { header, data } => {
                let start = header.message_start_time;
                let at = self.complete_bytes;
                let mut msgs = Vec::new();
                let mut failed = None;
                match validate::decode_chunk(&header, &data) {
                    Err(e) => failed = Some(e),
                    Ok(records) => {
                        for framed in validate::chunk_records(&records) {
                            let parsed = framed.and_then(|(opcode, body)| {
                                mcap::parse_record(opcode, body)
                                    .map_err(|e| format!("record with opcode {opcode:#04x}: {e}"))
                            });
                            match parsed {
                                Err(e) => {
                                    failed = Some(e);
                                    break;
                                }
                                Ok(Record::Message { header, data }) => {
                                    msgs.push((header, data.into_owned()))
                                }
                                Ok(other) => self.define(&other),
                            }
                        }
                    }
                }
                if let Some(why) = failed {
                    self.report.skipped.record(
                        "bad_chunk",
                        at,
                        format!("chunk ending at byte {at}: {why}"),
                    );
                    return;
                }
                self.report.chunks += 1;
                self.release(start, usize::MAX);
                for (h, d) in msgs {
                    if let Some(m) = self.message(h, &d) {
                        self.push(m);
                    }
                }
                self.release(0, REORDER_WINDOW);
            }
            Record::DataEnd(_) => self.report.saw_data_end = true,
            _ => {}
        }
    }
}

impl<R: Read> Iterator for McapReader<R> {
    type Item = Result<RawMessage>;

    /// The next raw-channel message (other channels are passed over).
    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.next_message()? {
                Err(e) => return Some(Err(e)),
                Ok(m) if m.channel.is_raw() => {
                    return Some(Ok(RawMessage {
                        stream: m.stream(),
                        log_time: m.log_time,
                        data: m.data,
                    }))
                }
                Ok(_) => {}
            }
        }
    }
}
