//! Decoding whatever a source holds: the one loop behind `inspect` and `decode`.
//!
//! A [`lidarnav_record::Source`] gives raw messages (UDP payloads, serial reads) with their
//! host times; each stream goes through its decoder (VLP-16 data and position packets, the MIP
//! and SBP streaming parsers) and every decoded item is handed to a callback. Everything a
//! decoder refuses is counted per stream in a [`SkipStats`].
use anyhow::Context;
use lidarnav_core::{HostTime, SkipStats};
use lidarnav_mip::{MipPacket, MipParser};
use lidarnav_record::{open_source, Stream};
use lidarnav_sbp::{SbpMessage, SbpParser};
use lidarnav_velodyne::{
    decode_position_packet, Decoder, DecoderConfig, PacketInfo, Point, PositionPacket, TimeResolver,
};
use std::path::Path;

/// One decoded item.
pub enum Item<'a> {
    /// A VLP-16 data packet: its facts and its points (time = sensor time, s past the hour
    /// plus the resolved hour when a position packet or the host clock gave it).
    Lidar {
        host: HostTime,
        info: PacketInfo,
        points: &'a [Point],
    },
    /// A VLP-16 position packet.
    Position {
        host: HostTime,
        packet: PositionPacket,
    },
    /// A MIP packet (offset = byte offset in the stream).
    Mip { host: HostTime, packet: MipPacket },
    /// An SBP message.
    Sbp { host: HostTime, message: SbpMessage },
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
    pub kind: String,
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
}

/// Decodes every message of `path`, calling `f` for each decoded item.
pub fn decode_file(
    path: &Path,
    opts: &AcquireOptions,
    f: &mut dyn FnMut(Item<'_>) -> anyhow::Result<()>,
) -> anyhow::Result<SourceStats> {
    let mut src = open_source(path).with_context(|| format!("opening {}", path.display()))?;
    let info = src.info();
    let mut stats = SourceStats {
        path: path.display().to_string(),
        kind: format!("{:?}", info.kind),
        host_times: info.host_times,
        ..Default::default()
    };
    let mut vlp = Decoder::new(opts.decoder.clone());
    let mut pts: Vec<Point> = Vec::with_capacity(384);
    let mut hours = TimeResolver::new();
    let mut mip = MipParser::new();
    let mut sbp = SbpParser::new();
    let mut index: u64 = 0;
    for msg in src.by_ref() {
        let msg = match msg {
            Ok(m) => m,
            Err(e) => {
                stats.truncated = Some(e.to_string());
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
                        host,
                        info: pinfo,
                        points: &pts,
                    })?,
                    Err(e) => st.skips.record(e.kind(), index, e.to_string()),
                }
            }
            Stream::VlpPosition => match decode_position_packet(&msg.data) {
                Ok(p) => {
                    hours.observe_position(&p, host_opt);
                    f(Item::Position { host, packet: p })?
                }
                Err(e) => st.skips.record(e.kind(), index, e.to_string()),
            },
            Stream::Mip => {
                mip.push(&msg.data);
                while let Some(p) = mip.next_packet() {
                    f(Item::Mip { host, packet: p })?;
                }
            }
            Stream::Sbp => {
                sbp.push(&msg.data);
                while let Some(m) = sbp.next_message() {
                    f(Item::Sbp { host, message: m })?;
                }
            }
            _ => {}
        }
    }
    mip.finish();
    while let Some(p) = mip.next_packet() {
        f(Item::Mip {
            host: HostTime(0),
            packet: p,
        })?;
    }
    sbp.finish();
    while let Some(m) = sbp.next_message() {
        f(Item::Sbp {
            host: HostTime(0),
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
