//! lidarnav recordings: MCAP files of raw wire bytes, read and written.
//!
//! # Recording format
//!
//! A lidarnav recording is an [MCAP](https://mcap.dev/spec) file that holds the sensors' wire
//! bytes exactly as the host received them, so any decoder change can be replayed on old
//! drives:
//!
//! - raw channels are schemaless (schema id 0) with message encoding
//!   `application/octet-stream` ([`RAW_ENCODING`]), one topic per stream ([`Stream`]):
//!
//!   | topic | one message is |
//!   |---|---|
//!   | `/vlp16/data` | one UDP payload received on port 2368 (1206 bytes) |
//!   | `/vlp16/position` | one UDP payload received on port 8308 (512 bytes) |
//!   | `/imu/mip` | one serial read of the MIP port, as it arrived (packets may be split or joined) |
//!   | `/gnss/sbp` | one serial read of the SBP port, as it arrived |
//!   | `/autopilot/mavlink` | one read of the MAVLink link, as it arrived |
//!
//! - `log_time` = `publish_time` = host receive time, ns since the Unix epoch
//!   ([`HostTime`]); `sequence` counts messages per channel from 0.
//! - Further channels (decoded data, the simulator's ground truth, map, plan) use MCAP's
//!   well-known encodings on their own topics: JSON messages (message encoding `json`, schema
//!   encoding `jsonschema`), including JSON-encoded Foxglove schemas (`foxglove.PointCloud`,
//!   `foxglove.PoseInFrame`, `foxglove.FrameTransform`, see [`foxglove`]) so a run replays in
//!   Foxglove.
//!
//! # Durability
//!
//! [`RecordWriter`] writes zstd-compressed chunks and closes a chunk when it holds 4 MiB of
//! uncompressed records or when 1 s (host wall clock, or log time) has passed since the chunk's
//! first message, whichever comes first ([`WriterOptions`]); the bounds are checked when a
//! message is written, so a logger whose inputs may pause calls [`RecordWriter::flush`] from
//! an idle timer. A closed chunk is flushed out of the buffered writer to the OS (no fsync), so
//! a crash of the process loses at most the open chunk: [`McapReader`] reads a file without a
//! summary, or cut anywhere, up to its last complete record and reports the loss in its
//! [`ReadReport`].
//!
//! # Sources
//!
//! [`open_source`] gives one [`Source`] of [`RawMessage`]s for a recording (MCAP), a pcap /
//! pcapng capture (via `lidarnav_velodyne::pcap`), a raw SBP serial log or a raw MIP serial
//! log, recognised by content first and by extension (`.mcap`, `.pcap` / `.pcapng`, `.sbp`,
//! `.bin` / `.mip`) only when the content says nothing ([`detect`]). Raw serial logs carry no
//! host time: see [`SourceInfo::host_times`].
//!
//! # Errors
//!
//! Workspace convention: an error's `Display` says only its own layer (what was being done,
//! where); the cause is its `source()`, never repeated in the message. Print the whole chain
//! joined by `": "` (anyhow's `{:#}`), e.g. `x.pcap: I/O error while opening the file: No such
//! file or directory (os error 2)`.
pub mod detect;
pub mod foxglove;
mod reader;
mod source;
mod validate;
mod writer;

pub use detect::{detect, Basis, Detection, Evidence, SourceKind};
/// Chunk compression of [`WriterOptions`] (re-exported from the `mcap` crate).
pub use mcap::Compression;
pub use reader::{ChannelInfo, Loss, McapMessage, McapReader, ReadReport};
pub use source::{open_source, open_source_as, RawFileSource, Source, SourceInfo};
pub use writer::{RecordWriter, WriterOptions};

use lidarnav_core::HostTime;

/// Message encoding of the raw channels.
pub const RAW_ENCODING: &str = "application/octet-stream";
/// Message encoding of JSON channels.
pub const JSON_ENCODING: &str = "json";
/// Schema encoding of JSON channels.
pub const JSON_SCHEMA_ENCODING: &str = "jsonschema";

/// A raw input stream of the rover, named by its recording topic.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stream {
    /// VLP-16 data packets (UDP port 2368), `/vlp16/data`.
    VlpData,
    /// VLP-16 position packets (UDP port 8308), `/vlp16/position`.
    VlpPosition,
    /// MicroStrain MIP serial bytes, `/imu/mip`.
    Mip,
    /// Swift SBP serial bytes, `/gnss/sbp`.
    Sbp,
    /// MAVLink bytes, `/autopilot/mavlink`.
    Mavlink,
    /// Any other raw topic.
    Other(String),
}

impl Stream {
    /// The recording topic.
    pub fn topic(&self) -> &str {
        match self {
            Stream::VlpData => "/vlp16/data",
            Stream::VlpPosition => "/vlp16/position",
            Stream::Mip => "/imu/mip",
            Stream::Sbp => "/gnss/sbp",
            Stream::Mavlink => "/autopilot/mavlink",
            Stream::Other(t) => t,
        }
    }
    /// The stream of a topic (unknown topics are [`Stream::Other`]).
    pub fn from_topic(topic: &str) -> Stream {
        match topic {
            "/vlp16/data" => Stream::VlpData,
            "/vlp16/position" => Stream::VlpPosition,
            "/imu/mip" => Stream::Mip,
            "/gnss/sbp" => Stream::Sbp,
            "/autopilot/mavlink" => Stream::Mavlink,
            t => Stream::Other(t.to_string()),
        }
    }
    /// The stream of a UDP datagram by destination port: 2368 and 8308 are the VLP-16's, any
    /// other port is `Other("/udp/<port>")`.
    pub fn from_udp_port(port: u16) -> Stream {
        match port {
            2368 => Stream::VlpData,
            8308 => Stream::VlpPosition,
            p => Stream::Other(format!("/udp/{p}")),
        }
    }
}

/// One raw message: the bytes of one UDP payload or one serial read, as received.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawMessage {
    pub stream: Stream,
    /// Host receive time (MCAP `log_time`; for pcap the capture time; for raw serial logs
    /// [`HostTime(0)`](HostTime), see [`SourceInfo::host_times`]).
    pub log_time: HostTime,
    pub data: Vec<u8>,
}

/// What went wrong, and where.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// I/O error while doing `what`.
    #[error("I/O error while {what}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
    /// An error from the `mcap` crate while doing `what`.
    #[error("MCAP error while {what}")]
    Mcap {
        what: String,
        #[source]
        source: mcap::McapError,
    },
    /// A value could not be encoded as JSON.
    #[error("cannot encode a message on {topic} as JSON")]
    Json {
        topic: String,
        #[source]
        source: serde_json::Error,
    },
    /// A JSON message could not be decoded.
    #[error("cannot decode the JSON message on {topic} at log time {log_time}")]
    JsonDecode {
        topic: String,
        log_time: HostTime,
        #[source]
        source: serde_json::Error,
    },
    /// A negative log time (before 1970) cannot be stored as MCAP's unsigned `log_time`.
    #[error("log time {0:?} is before the Unix epoch")]
    NegativeTime(HostTime),
    /// A topic was first used with another encoding or schema.
    #[error("topic {topic} already has message encoding {had}, not {wanted}")]
    ChannelConflict {
        topic: String,
        had: String,
        wanted: String,
    },
    /// The file does not start like an MCAP file (or is empty).
    #[error("not an MCAP file: {0}")]
    NotMcap(String),
    /// A capture file error.
    #[error(transparent)]
    Pcap(#[from] lidarnav_velodyne::pcap::PcapError),
    /// The content is no format a source reads (no magic bytes, no SBP or MIP frames at the
    /// start) and the extension does not name a serial log (`claimed`: what it names).
    #[error("{}", unrecognised(*.claimed, head, *.empty, *.gzip))]
    Unrecognised {
        /// The kind the extension stands for, if any.
        claimed: Option<SourceKind>,
        /// The first bytes, hex.
        head: String,
        empty: bool,
        /// The file is gzip-compressed.
        gzip: bool,
    },
    /// Writing after [`RecordWriter::finish`].
    #[error("the recording was already finished")]
    Finished,
    /// An error in the file at `path`.
    #[error("{}", path.display())]
    AtPath {
        path: std::path::PathBuf,
        #[source]
        source: Box<RecordError>,
    },
}

impl RecordError {
    pub(crate) fn io(what: impl Into<String>, source: std::io::Error) -> Self {
        RecordError::Io {
            what: what.into(),
            source,
        }
    }
    pub(crate) fn mcap(what: impl Into<String>, source: mcap::McapError) -> Self {
        RecordError::Mcap {
            what: what.into(),
            source,
        }
    }
    pub(crate) fn at(self, path: &std::path::Path) -> Self {
        RecordError::AtPath {
            path: path.to_path_buf(),
            source: Box::new(self),
        }
    }
}

fn unrecognised(claimed: Option<SourceKind>, head: &str, empty: bool, gzip: bool) -> String {
    let what = match claimed {
        Some(k) => format!("not {}", k.with_article()),
        None => "unknown format".to_string(),
    };
    if empty {
        return format!("{what}: the file is empty");
    }
    let hint = if gzip {
        "; it is gzip-compressed: decompress it first (gunzip)"
    } else {
        "; give --format mcap|pcap|sbp|mip if you know what it is"
    };
    format!(
        "{what}: it starts with {head}, not with the MCAP or a pcap/pcapng magic number, and \
         no SBP frames or MIP packets were found in its first {} bytes{hint}",
        detect::SNIFF_BYTES
    )
}

pub type Result<T, E = RecordError> = std::result::Result<T, E>;
