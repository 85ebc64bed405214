//! [`RecordWriter`]: MCAP recordings, zstd-chunked, bounded chunks for live logging.
use crate::{RecordError, Result, Stream, JSON_ENCODING, JSON_SCHEMA_ENCODING, RAW_ENCODING};
use lidarnav_core::HostTime;
use mcap::records::MessageHeader;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;
use std::time::{Duration, Instant};

/// How a [`RecordWriter`] writes.
#[derive(Clone, Debug)]
pub struct WriterOptions {
    /// Chunk compression: `Some(Zstd)` (default), `Some(Lz4)` or `None`.
    pub compression: Option<mcap::Compression>,
    /// Close the open chunk once its messages hold this many uncompressed bytes (default 4 MiB).
    pub max_chunk_bytes: u64,
    /// Close the open chunk once this much time has passed since its first message, on the
    /// host wall clock or in log time (default 1 s).
    pub max_chunk_duration: Duration,
    /// zstd compression level (0 = zstd's default).
    pub compression_level: u32,
    /// The MCAP header's profile string (default empty: a lidarnav recording).
    pub profile: String,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            compression: Some(mcap::Compression::Zstd),
            max_chunk_bytes: 4 << 20,
            max_chunk_duration: Duration::from_secs(1),
            compression_level: 0,
            profile: String::new(),
        }
    }
}

struct Chan {
    id: u16,
    encoding: String,
    schema: Option<String>,
    sequence: u32,
}

/// Writes a lidarnav recording (see the crate docs for the format).
///
/// Messages are written as they come; [`RecordWriter::finish`] writes the summary section
/// (indexes, statistics) and the footer. Without `finish` (a crash) the file still holds every
/// closed chunk, and [`crate::McapReader`] reads it.
pub struct RecordWriter<W: Write + Seek = BufWriter<File>> {
    inner: mcap::Writer<W>,
    opts: WriterOptions,
    channels: HashMap<String, Chan>,
    schemas: HashMap<(String, String), u16>,
    /// Wall clock and log time of the open chunk's first message.
    chunk_open: Option<(Instant, u64)>,
    /// Uncompressed bytes of the message records in the open chunk.
    chunk_bytes: u64,
    finished: bool,
    messages: u64,
}

impl RecordWriter<BufWriter<File>> {
    /// Creates (truncates) a recording at `path` with the default options.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        Self::create_with(path, WriterOptions::default())
    }

    /// Creates (truncates) a recording at `path`.
    pub fn create_with(path: impl AsRef<Path>, opts: WriterOptions) -> Result<Self> {
        let path = path.as_ref();
        let f = File::create(path)
            .map_err(|e| RecordError::io("creating the recording", e).at(path))?;
        Self::new(BufWriter::with_capacity(1 << 16, f), opts).map_err(|e| e.at(path))
    }
}

impl<W: Write + Seek> RecordWriter<W> {
    /// Starts a recording on `w`.
    pub fn new(w: W, opts: WriterOptions) -> Result<Self> {
        let mut mo = mcap::WriteOptions::new()
            .compression(opts.compression)
            // chunks are closed here (see `write_message`), so that every closed chunk is
            // also flushed out of the buffered writer
            .chunk_size(None)
            .profile(opts.profile.clone())
            .library(format!("lidarnav-record {}", env!("CARGO_PKG_VERSION")))
            .compression_threads(0);
        if opts.compression_level > 0 {
            mo = mo.compression_level(opts.compression_level);
        }
        let inner = mo
            .create(w)
            .map_err(|e| RecordError::mcap("starting the recording", e))?;
        Ok(RecordWriter {
            inner,
            opts,
            channels: HashMap::new(),
            schemas: HashMap::new(),
            chunk_open: None,
            chunk_bytes: 0,
            finished: false,
            messages: 0,
        })
    }

    /// Writes one raw message (one UDP payload or serial read) of `stream`.
    pub fn write_raw(&mut self, stream: &Stream, log_time: HostTime, bytes: &[u8]) -> Result<()> {
        let id = self.channel(stream.topic(), RAW_ENCODING, None)?;
        self.write_message(id, log_time, bytes)
    }

    /// Writes `value` as a JSON message on `topic`, with a JSON schema named `schema_name`
    /// (the schema data is the permissive `{"type":"object"}`; use
    /// [`RecordWriter::write_json_with_schema`] to give the real schema).
    pub fn write_json<T: Serialize + ?Sized>(
        &mut self,
        topic: &str,
        schema_name: &str,
        log_time: HostTime,
        value: &T,
    ) -> Result<()> {
        self.write_json_with_schema(topic, schema_name, r#"{"type":"object"}"#, log_time, value)
    }

    /// Writes `value` as a JSON message on `topic` with the JSON schema `schema` (its text).
    /// A topic's schema is fixed by its first message.
    pub fn write_json_with_schema<T: Serialize + ?Sized>(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &str,
        log_time: HostTime,
        value: &T,
    ) -> Result<()> {
        let data = serde_json::to_vec(value).map_err(|source| RecordError::Json {
            topic: topic.to_string(),
            source,
        })?;
        let sid = self.schema(schema_name, schema)?;
        let id = self.channel(topic, JSON_ENCODING, Some((schema_name, sid)))?;
        self.write_message(id, log_time, &data)
    }

    /// Closes the open chunk now (e.g. from an idle timer), so everything written so far is
    /// complete on disk (handed to the OS).
    pub fn flush(&mut self) -> Result<()> {
        if self.finished {
            return Err(RecordError::Finished);
        }
        self.inner
            .flush()
            .map_err(|e| RecordError::mcap("flushing the recording", e))?;
        self.chunk_open = None;
        self.chunk_bytes = 0;
        Ok(())
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Writes the summary section and footer and flushes; returns the number of messages.
    pub fn finish(&mut self) -> Result<u64> {
        if self.finished {
            return Err(RecordError::Finished);
        }
        self.finished = true;
        self.inner
            .finish()
            .map_err(|e| RecordError::mcap("finishing the recording", e))?;
        Ok(self.messages)
    }

    /// Finishes (if not yet) and returns the underlying writer.
    pub fn into_inner(mut self) -> Result<W> {
        if !self.finished {
            self.finish()?;
        }
        Ok(self.inner.into_inner())
    }

    fn schema(&mut self, name: &str, data: &str) -> Result<u16> {
        let key = (name.to_string(), data.to_string());
        if let Some(&id) = self.schemas.get(&key) {
            return Ok(id);
        }
        if self.finished {
            return Err(RecordError::Finished);
        }
        let id = self
            .inner
            .add_schema(name, JSON_SCHEMA_ENCODING, data.as_bytes())
            .map_err(|e| RecordError::mcap(format!("adding schema {name}"), e))?;
        self.schemas.insert(key, id);
        Ok(id)
    }

    fn channel(&mut self, topic: &str, encoding: &str, schema: Option<(&str, u16)>) -> Result<u16> {
        if let Some(c) = self.channels.get(topic) {
            let same_schema = c.schema.as_deref() == schema.map(|s| s.0);
            if c.encoding != encoding || !same_schema {
                return Err(RecordError::ChannelConflict {
                    topic: topic.to_string(),
                    had: format!("{} ({:?})", c.encoding, c.schema),
                    wanted: format!("{encoding} ({:?})", schema.map(|s| s.0)),
                });
            }
            return Ok(c.id);
        }
        if self.finished {
            return Err(RecordError::Finished);
        }
        let id = self
            .inner
            .add_channel(schema.map_or(0, |s| s.1), topic, encoding, &BTreeMap::new())
            .map_err(|e| RecordError::mcap(format!("adding channel {topic}"), e))?;
        self.channels.insert(
            topic.to_string(),
            Chan {
                id,
                encoding: encoding.to_string(),
                schema: schema.map(|s| s.0.to_string()),
                sequence: 0,
            },
        );
        Ok(id)
    }

    fn write_message(&mut self, channel_id: u16, log_time: HostTime, data: &[u8]) -> Result<()> {
        if self.finished {
            return Err(RecordError::Finished);
        }
        let t =
            u64::try_from(log_time.as_nanos()).map_err(|_| RecordError::NegativeTime(log_time))?;
        // bounded chunks: close the open one (and flush it to the OS) once it is old or big
        // enough
        if let Some((wall, first)) = self.chunk_open {
            let span = Duration::from_nanos(t.saturating_sub(first));
            if wall.elapsed() >= self.opts.max_chunk_duration
                || span >= self.opts.max_chunk_duration
                || self.chunk_bytes >= self.opts.max_chunk_bytes
            {
                self.flush()?;
            }
        }
        let seq = self
            .channels
            .values_mut()
            .find(|c| c.id == channel_id)
            .map(|c| {
                let s = c.sequence;
                c.sequence = c.sequence.wrapping_add(1);
                s
            })
            .unwrap_or(0);
        let header = MessageHeader {
            channel_id,
            sequence: seq,
            log_time: t,
            publish_time: t,
        };
        self.inner
            .write_to_known_channel(&header, data)
            .map_err(|e| RecordError::mcap("writing a message", e))?;
        if self.chunk_open.is_none() {
            self.chunk_open = Some((Instant::now(), t));
        }
        // message record: opcode, length, channel id, sequence, two times, data
        self.chunk_bytes += 1 + 8 + 2 + 4 + 8 + 8 + data.len() as u64;
        self.messages += 1;
        Ok(())
    }
}
