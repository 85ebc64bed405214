//! pcap / pcapng capture files → UDP datagrams.
//!
//! The container is read with `pcap-parser` (both formats, any endianness, µs/ns and pcapng
//! `if_tsresol` time stamps), the frames with `etherparse` (Ethernet II, one or two VLAN tags,
//! IPv4/IPv6, UDP; also Linux cooked capture, raw IP and BSD loopback link types). Frames that
//! are not whole UDP datagrams are counted in [`SkipStats`] by reason and skipped:
//! `not_udp`, `ip_fragment`, `truncated_frame` (captured shorter than on the wire),
//! `malformed_frame`, `unsupported_linktype`, `zero_length_udp`, and — with
//! [`PcapReader::velodyne_only`] — `odd_size_udp` (neither 1206 nor 512 bytes).
use crate::packet::{DATA_PACKET_SIZE, POSITION_PACKET_SIZE};
use etherparse::{NetSlice, SlicedPacket, TransportSlice};
use lidarnav_core::{HostTime, SkipStats};
use pcap_parser::{Linktype, PcapBlockOwned, PcapError as PpError};
use std::io::Read;
use std::net::IpAddr;
use thiserror::Error;

/// One UDP datagram from a capture or a socket.
#[derive(Clone, Debug, PartialEq)]
pub struct Datagram {
    /// Capture time stamp (pcap) or host receive time (socket).
    pub time: HostTime,
    pub src: IpAddr,
    pub src_port: u16,
    pub dst_port: u16,
    pub payload: Vec<u8>,
}

impl Datagram {
    /// Whether the payload has a data packet's size.
    pub fn is_data_packet(&self) -> bool {
        self.payload.len() == DATA_PACKET_SIZE
    }
    /// Whether the payload has a position packet's size.
    pub fn is_position_packet(&self) -> bool {
        self.payload.len() == POSITION_PACKET_SIZE
    }
}

/// A capture file that cannot be read on.
#[derive(Debug, Error)]
pub enum PcapError {
    #[error("not a pcap or pcapng file (or the file is empty)")]
    NotACapture,
    #[error("read error in the capture file")]
    Io(#[from] std::io::Error),
    #[error("capture file is truncated: the record at byte {offset} is incomplete")]
    Truncated { offset: u64 },
    #[error("capture file is corrupt at byte {offset}: {detail}")]
    Corrupt { offset: u64, detail: String },
    #[error("capture record at byte {offset} is larger than {max} bytes")]
    RecordTooLarge { offset: u64, max: usize },
}

#[derive(Clone, Copy, Debug)]
struct Iface {
    linktype: Linktype,
    /// Units per second of the time stamps.
    ts_units: u64,
    ts_offset: i64,
}

/// Reads UDP datagrams out of a pcap or pcapng stream.
pub struct PcapReader<'r> {
    inner: Box<dyn pcap_parser::traits::PcapReaderIterator + 'r>,
    legacy: Option<Iface>,
    ifaces: Vec<Iface>,
    stats: SkipStats,
    velodyne_only: bool,
    frame_index: u64,
    done: bool,
}

const MAX_RECORD: usize = 1 << 20;

impl<'r> PcapReader<'r> {
    /// Opens a capture; yields every UDP datagram with a non-empty payload.
    pub fn new<R: Read + 'r>(reader: R) -> Result<Self, PcapError> {
        let inner = match pcap_parser::create_reader(65536, reader) {
            Ok(r) => r,
            Err(PpError::ReadError) => {
                return Err(PcapError::Io(std::io::Error::other("read failed")))
            }
            Err(PpError::Incomplete(_)) => return Err(PcapError::Truncated { offset: 0 }),
            Err(_) => return Err(PcapError::NotACapture),
        };
        Ok(PcapReader {
            inner,
            legacy: None,
            ifaces: Vec::new(),
            stats: SkipStats::new(),
            velodyne_only: false,
            frame_index: 0,
            done: false,
        })
    }

    /// Only yield datagrams of Velodyne size (1206 or 512 bytes); count others as `odd_size_udp`.
    pub fn velodyne_only(mut self) -> Self {
        self.velodyne_only = true;
        self
    }

    /// What was skipped so far; positions are frame indices (0-based, in file order).
    pub fn skip_stats(&self) -> &SkipStats {
        &self.stats
    }

    /// Frames read so far (skipped or not).
    pub fn frames(&self) -> u64 {
        self.frame_index
    }

    /// The next datagram; `None` at the end of the file. After an error the reader is done.
    pub fn next_datagram(&mut self) -> Option<Result<Datagram, PcapError>> {
        if self.done {
            return None;
        }
        loop {
            let (consumed, frame) = match self.inner.next() {
                Ok((n, block)) => {
                    let frame = match block {
                        PcapBlockOwned::LegacyHeader(h) => {
                            self.legacy = Some(Iface {
                                linktype: h.network,
                                ts_units: if h.is_nanosecond_precision() {
                                    1_000_000_000
                                } else {
                                    1_000_000
                                },
                                ts_offset: 0,
                            });
                            None
                        }
                        PcapBlockOwned::Legacy(b) => {
                            let iface = self.legacy.unwrap_or(Iface {
                                linktype: Linktype::ETHERNET,
                                ts_units: 1_000_000,
                                ts_offset: 0,
                            });
                            let ns = b.ts_sec as i64 * 1_000_000_000
                                + b.ts_usec as i64 * (1_000_000_000 / iface.ts_units as i64);
                            Some(parse_frame(
                                &mut self.stats,
                                &mut self.frame_index,
                                self.velodyne_only,
                                iface,
                                HostTime(ns),
                                b.data,
                                b.caplen < b.origlen,
                            ))
                        }
                        PcapBlockOwned::NG(pcap_parser::Block::SectionHeader(_)) => {
                            self.ifaces.clear();
                            None
                        }
                        PcapBlockOwned::NG(pcap_parser::Block::InterfaceDescription(idb)) => {
                            self.ifaces.push(Iface {
                                linktype: idb.linktype,
                                ts_units: idb.ts_resolution().unwrap_or(1_000_000).max(1),
                                ts_offset: idb.ts_offset(),
                            });
                            None
                        }
                        PcapBlockOwned::NG(pcap_parser::Block::EnhancedPacket(epb)) => {
                            match self.ifaces.get(epb.if_id as usize).copied() {
                                Some(iface) => {
                                    let raw = ((epb.ts_high as u64) << 32) | epb.ts_low as u64;
                                    let ns =
                                        ((raw as i128 * 1_000_000_000 / iface.ts_units as i128)
                                            as i64)
                                            .saturating_add(
                                                iface.ts_offset.saturating_mul(1_000_000_000),
                                            );
                                    let data =
                                        &epb.data[..(epb.caplen as usize).min(epb.data.len())];
                                    Some(parse_frame(
                                        &mut self.stats,
                                        &mut self.frame_index,
                                        self.velodyne_only,
                                        iface,
                                        HostTime(ns),
                                        data,
                                        epb.caplen < epb.origlen,
                                    ))
                                }
                                None => {
                                    self.stats.record(
                                        "unknown_interface",
                                        self.frame_index,
                                        format!(
                                            "enhanced packet for interface {} not described",
                                            epb.if_id
                                        ),
                                    );
                                    self.frame_index += 1;
                                    None
                                }
                            }
                        }
                        PcapBlockOwned::NG(pcap_parser::Block::SimplePacket(spb)) => {
                            match self.ifaces.first().copied() {
                                Some(iface) => {
                                    let len = (spb.origlen as usize).min(spb.data.len());
                                    Some(parse_frame(
                                        &mut self.stats,
                                        &mut self.frame_index,
                                        self.velodyne_only,
                                        iface,
                                        HostTime(0),
                                        &spb.data[..len],
                                        false,
                                    ))
                                }
                                None => None,
                            }
                        }
                        PcapBlockOwned::NG(_) => None,
                    };
                    (n, frame)
                }
                Err(PpError::Eof) => {
                    self.done = true;
                    return None;
                }
                Err(PpError::UnexpectedEof) => {
                    self.done = true;
                    return Some(Err(PcapError::Truncated {
                        offset: self.inner.consumed() as u64,
                    }));
                }
                Err(PpError::Incomplete(_)) => {
                    if self.inner.reader_exhausted() {
                        self.done = true;
                        return Some(Err(PcapError::Truncated {
                            offset: self.inner.consumed() as u64,
                        }));
                    }
                    let refill = self
                        .inner
                        .refill()
                        .map_err(|e| matches!(e, PpError::BufferTooSmall));
                    if let Err(too_small) = refill {
                        self.done = true;
                        let offset = self.inner.consumed() as u64;
                        return Some(Err(match too_small {
                            true => PcapError::RecordTooLarge {
                                offset,
                                max: MAX_RECORD,
                            },
                            false => PcapError::Corrupt {
                                offset,
                                detail: "refill failed".into(),
                            },
                        }));
                    }
                    continue;
                }
                Err(PpError::BufferTooSmall) => {
                    let size = self.inner.data().len().max(65536) * 2;
                    if size > MAX_RECORD || !self.inner.grow(size) {
                        self.done = true;
                        return Some(Err(PcapError::RecordTooLarge {
                            offset: self.inner.consumed() as u64,
                            max: MAX_RECORD,
                        }));
                    }
                    if let Err(_e) = self.inner.refill() {
                        self.done = true;
                        return Some(Err(PcapError::Corrupt {
                            offset: self.inner.consumed() as u64,
                            detail: "refill failed".into(),
                        }));
                    }
                    continue;
                }
                Err(e) => {
                    self.done = true;
                    let detail = format!("{e:?}");
                    return Some(Err(PcapError::Corrupt {
                        offset: self.inner.consumed() as u64,
                        detail: detail.chars().take(120).collect(),
                    }));
                }
            };
            self.inner.consume(consumed);
            match frame {
                Some(Some(d)) => return Some(Ok(d)),
                _ => continue,
            }
        }
    }
}

/// Parses one link-layer frame; counts and returns `None` when it is not a usable datagram.
fn parse_frame(
    stats: &mut SkipStats,
    frame_index: &mut u64,
    velodyne_only: bool,
    iface: Iface,
    time: HostTime,
    data: &[u8],
    truncated: bool,
) -> Option<Datagram> {
    let idx = *frame_index;
    *frame_index += 1;
    if truncated {
        stats.record(
            "truncated_frame",
            idx,
            "frame captured shorter than on the wire",
        );
        return None;
    }
    let sliced = match iface.linktype {
        Linktype::ETHERNET => SlicedPacket::from_ethernet(data),
        Linktype::LINUX_SLL => SlicedPacket::from_linux_sll(data),
        Linktype::RAW | Linktype::IPV4 | Linktype::IPV6 => SlicedPacket::from_ip(data),
        Linktype::NULL | Linktype::LOOP => match data.get(4..) {
            Some(rest) => SlicedPacket::from_ip(rest),
            None => {
                stats.record(
                    "malformed_frame",
                    idx,
                    "loopback frame shorter than 4 bytes",
                );
                return None;
            }
        },
        other => {
            stats.record(
                "unsupported_linktype",
                idx,
                format!("link type {}", other.0),
            );
            return None;
        }
    };
    let p = match sliced {
        Ok(p) => p,
        Err(e) => {
            stats.record("malformed_frame", idx, e.to_string());
            return None;
        }
    };
    let (src, fragmented) = match &p.net {
        Some(NetSlice::Ipv4(v4)) => (
            IpAddr::V4(v4.header().source_addr()),
            v4.is_payload_fragmented(),
        ),
        Some(NetSlice::Ipv6(v6)) => (
            IpAddr::V6(v6.header().source_addr()),
            v6.is_payload_fragmented(),
        ),
        None => {
            stats.record("not_udp", idx, "no IP header");
            return None;
        }
    };
    if fragmented {
        stats.record(
            "ip_fragment",
            idx,
            "IP fragment (reassembly is not supported)",
        );
        return None;
    }
    let udp = match &p.transport {
        Some(TransportSlice::Udp(u)) => u,
        _ => {
            stats.record("not_udp", idx, "IP payload is not UDP");
            return None;
        }
    };
    let payload = udp.payload();
    if payload.is_empty() {
        stats.record("zero_length_udp", idx, "UDP datagram without payload");
        return None;
    }
    if velodyne_only && payload.len() != DATA_PACKET_SIZE && payload.len() != POSITION_PACKET_SIZE {
        stats.record(
            "odd_size_udp",
            idx,
            format!(
                "UDP payload of {} bytes is neither 1206 nor 512",
                payload.len()
            ),
        );
        return None;
    }
    Some(Datagram {
        time,
        src,
        src_port: udp.source_port(),
        dst_port: udp.destination_port(),
        payload: payload.to_vec(),
    })
}

impl Iterator for PcapReader<'_> {
    type Item = Result<Datagram, PcapError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_datagram()
    }
}
