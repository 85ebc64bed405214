//! Decoding whatever a source holds: the one loop behind `inspect` and `decode`.
//!
//! A [`lidarnav_record::Source`] gives raw messages (UDP payloads, serial reads) with their
//! host times; each stream goes through its decoder (VLP-16 data and position packets, the MIP
//! and SBP streaming parsers) and every decoded item is handed to a callback. Everything a
//! decoder refuses is counted per stream in a [`SkipStats`].
//!
//! The format of each file is recognised by its content (`lidarnav_record::detect`), the
//! extension being only a hint and `--format` ([`FormatArg`]) an override; every
//! disagreement is logged as a warning naming both and what was chosen.
use lidarnav_core::{HostTime, SkipStats};
use lidarnav_mip::{MipPacket, MipParser};
use lidarnav_record::{open_source_as, Detection, SourceKind, Stream};
use lidarnav_sbp::{SbpMessage, SbpParser};
use lidarnav_velodyne::{
    decode_position_packet, Decoder, DecoderConfig, PacketInfo, Point, PositionPacket, TimeResolver,
};
use std::path::Path;

/// `--format`: read every input as this format, whatever its content and name.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormatArg {
    /// MCAP recording.
    Mcap,
    /// pcap or pcapng capture of UDP datagrams.
    Pcap,
    /// Raw SBP serial log (Swift Piksi).
    Sbp,
    /// Raw MIP serial log (MicroStrain).
    Mip,
}

impl FormatArg {
    pub fn kind(self) -> SourceKind {
        match self {
            FormatArg::Mcap => SourceKind::Mcap,
            FormatArg::Pcap => SourceKind::Pcap,
            FormatArg::Sbp => SourceKind::SbpLog,
            FormatArg::Mip => SourceKind::MipLog,
        }
    }
}

/// Opens `path` as a source of the detected (or forced) format and warns about every
/// disagreement between the content, the extension and the choice.
pub fn open_input(
    path: &Path,
    format: Option<SourceKind>,
) -> anyhow::Result<(Box<dyn lidarnav_record::Source>, Detection)> {
    let (src, detection) = open_source_as(path, format)?;
    for note in detection.notes() {
        tracing::warn!("{}: {note}", path.display());
    }
    Ok((src, detection))
}

/// One decoded item. `host` is the host receive (or capture) time, `None` for raw serial
/// logs, which have none.
pub enum Item<'a> {
    /// A VLP-16 data packet: its facts and its points (time = sensor time, s past the hour
    /// plus the resolved hour when a position packet or the host clock gave it).
    Lidar {
        host: Option<HostTime>,
        info: PacketInfo,
        points: &'a [Point],
    },
    /// A VLP-16 position packet.
    Position {
        host: Option<HostTime>,
        packet: PositionPacket,
    },
    /// A MIP packet (offset = byte offset in the stream).
    Mip {
        host: Option<HostTime>,
        packet: MipPacket,
    },
    /// An SBP message.
    Sbp {
        host: Option<HostTime>,
        message: SbpMessage,
    },
}

/// Per-stream facts of a source.
#[derive(Default, Clone, Debug, serde::Serialize)]
pub struct StreamStats {
    pub messages: u64,
    pub bytes: u64,
    /// Host times of the first and last message, s since the epoch (None without host times).
    pub first_s: Option<f64>,
    pub last_s: Option<f64>,
    /// Largest interval between consecutive messages, s.
    pub max_gap_s: f64,
    /// Intervals longer than 5× the median interval.
    pub gaps: u64,
    #[serde(skip)]
    intervals: Vec<f64>,
    #[serde(skip)]
    last_ns: Option<i64>,
    pub skips: SkipStats,
}

impl StreamStats {
    fn observe(&mut self, host: HostTime, len: usize, host_times: bool) {
        self.messages += 1;
        self.bytes += len as u64;
        if !host_times {
            return;
        }
        let s = host.as_secs_f64();
        self.first_s.get_or_insert(s);
        self.last_s = Some(s);
        if let Some(l) = self.last_ns {
            let dt = (host.0 - l) as f64 * 1e-9;
            if dt >= 0.0 {
                self.intervals.push(dt);
                self.max_gap_s = self.max_gap_s.max(dt);
            }
        }
        self.last_ns = Some(host.0);
    }

    fn finish(&mut self) {
        if self.intervals.len() < 3 {
            return;
        }
        let mut v = self.intervals.clone();
        v.sort_by(f64::total_cmp);
        let median = v[v.len() / 2];
        if median > 0.0 {
            self.gaps = self.intervals.iter().filter(|d| **d > 5.0 * median).count() as u64;
        }
    }

    /// Messages per second over the span.
    pub fn rate_hz(&self) -> Option<f64> {
        let (a, b) = (self.first_s?, self.last_s?);
        (b > a).then(|| (self.messages.saturating_sub(1)) as f64 / (b - a))
    }
}

/// What a whole source held.
#[derive(Default, Debug, serde::Serialize)]
pub struct SourceStats {
    pub path: String,
    /// What the file was read as (`mcap`, `pcap`, `sbp`, `mip`).
    pub format: Option<SourceKind>,
    /// The format in words.
    pub kind: String,
    /// How the format was decided.
    pub detection: Option<Detection>,
    pub host_times: bool,
    pub streams: std::collections::BTreeMap<String, StreamStats>,
    /// Skips of the container itself (pcap frames that are not UDP, truncated MCAP, …).
    pub container_skips: SkipStats,
    /// Where the input ended early, if it did.
    pub truncated: Option<String>,
}

/// Options of the VLP-16 decoder.
#[derive(Clone, Debug, Default)]
pub struct AcquireOptions {
    pub decoder: DecoderConfig,
    /// `--format`.
    pub format: Option<SourceKind>,
}

/// Decodes every message of `path`, calling `f` for each decoded item.
pub fn decode_file(
    path: &Path,
    opts: &AcquireOptions,
    f: &mut dyn FnMut(Item<'_>) -> anyhow::Result<()>,
) -> anyhow::Result<SourceStats> {
    let (mut src, detection) = open_input(path, opts.format)?;
    let info = src.info();
    let mut stats = SourceStats {
        path: path.display().to_string(),
        format: Some(info.kind),
        kind: info.kind.to_string(),
        detection: Some(detection),
        host_times: info.host_times,
        ..Default::default()
    };
    let mut vlp = Decoder::new(opts.decoder.clone());
    let mut pts: Vec<Point> = Vec::with_capacity(384);
    let mut hours = TimeResolver::new();
    let mut mip = MipParser::new();
    let mut sbp = SbpParser::new();
    let mut index: u64 = 0;
    // the packets completed at the end of the stream arrived with the last read
    let (mut mip_host, mut sbp_host) = (None, None);
    for msg in src.by_ref() {
        let msg = match msg {
            Ok(m) => m,
            Err(e) => {
                stats.truncated = Some(lidarnav_core::error_chain(&e));
                break;
            }
        };
        index += 1;
        let host = msg.log_time;
        let host_opt = info.host_times.then_some(host);
        let name = msg.stream.topic().to_string();
        let st = stats.streams.entry(name).or_default();
        st.observe(host, msg.data.len(), info.host_times);
        match msg.stream {
            Stream::VlpData => {
                pts.clear();
                let toh = lidarnav_velodyne::packet_toh_us(&msg.data);
                let hour = toh.map(|t| hours.hour_start(t, host_opt).0).unwrap_or(0.0);
                match vlp.decode(&msg.data, hour, &mut pts) {
                    Ok(pinfo) => f(Item::Lidar {
                        host: host_opt,
                        info: pinfo,
                        points: &pts,
                    })?,
                    Err(e) => st.skips.record(e.kind(), index, e.to_string()),
                }
            }
            Stream::VlpPosition => match decode_position_packet(&msg.data) {
                Ok(p) => {
                    hours.observe_position(&p, host_opt);
                    f(Item::Position {
                        host: host_opt,
                        packet: p,
                    })?
                }
                Err(e) => st.skips.record(e.kind(), index, e.to_string()),
            },
            Stream::Mip => {
                mip_host = host_opt;
                mip.push(&msg.data);
                while let Some(p) = mip.next_packet() {
                    f(Item::Mip {
                        host: host_opt,
                        packet: p,
                    })?;
                }
            }
            Stream::Sbp => {
                sbp_host = host_opt;
                sbp.push(&msg.data);
                while let Some(m) = sbp.next_message() {
                    f(Item::Sbp {
                        host: host_opt,
                        message: m,
                    })?;
                }
            }
            _ => {}
        }
    }
    mip.finish();
    while let Some(p) = mip.next_packet() {
        f(Item::Mip {
            host: mip_host,
            packet: p,
        })?;
    }
    sbp.finish();
    while let Some(m) = sbp.next_message() {
        f(Item::Sbp {
            host: sbp_host,
            message: m,
        })?;
    }
    if let Some(st) = stats.streams.get_mut(Stream::Mip.topic()) {
        st.skips.merge(&mip.skips());
    }
    if let Some(st) = stats.streams.get_mut(Stream::Sbp.topic()) {
        st.skips.merge(&sbp.skips());
    }
    for st in stats.streams.values_mut() {
        st.finish();
    }
    stats.container_skips = src.skipped();
    if stats.truncated.is_none() {
        stats.truncated = src.loss().map(|l| {
            format!(
                "{}: {} bytes unusable after the last complete record at byte {}",
                l.reason, l.lost_bytes, l.complete_bytes
            )
        });
    }
    Ok(stats)
}
