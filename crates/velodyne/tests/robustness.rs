//! Bad input (truncated, bit-flipped, random) never panics and never yields points; capture
//! files with non-Velodyne traffic count what they skip; the live UDP source on 127.0.0.1;
//! azimuth interpolation across a field-of-view gap.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use common::*;
use etherparse::PacketBuilder;
use lidarnav_core::{HostTime, SkipStats};
use lidarnav_velodyne::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Duration;

fn real_data_packets() -> Vec<Vec<u8>> {
    datagrams("sample_velodyne_vlp16_gps.pcap.gz")
        .into_iter()
        .filter(|d| d.is_data_packet())
        .map(|d| d.payload)
        .collect()
}

/// Decodes like a pipeline would: an error is a counted skip and adds no point.
fn decode_counting(
    dec: &mut Decoder,
    payload: &[u8],
    out: &mut Vec<Point>,
    skips: &mut SkipStats,
    i: u64,
) {
    let before = out.len();
    match dec.decode(payload, 0.0, out) {
        Ok(info) => assert_eq!(out.len() - before, info.points),
        Err(e) => {
            assert_eq!(out.len(), before, "an error must add no point");
            skips.record(e.kind(), i, e.to_string());
        }
    }
}

#[test]
fn truncated_packets_are_counted_skips() {
    let pkts = real_data_packets();
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut out = Vec::new();
    let mut skips = SkipStats::new();
    for (i, len) in (0..DATA_PACKET_SIZE).step_by(7).enumerate() {
        decode_counting(&mut dec, &pkts[0][..len], &mut out, &mut skips, i as u64);
    }
    let mut longer = pkts[0].clone();
    longer.push(0);
    decode_counting(&mut dec, &longer, &mut out, &mut skips, 999);
    assert!(out.is_empty());
    assert_eq!(skips.count("bad_length"), skips.total());
    assert_eq!(skips.total() as usize, DATA_PACKET_SIZE.div_ceil(7) + 1);
}

#[test]
fn random_bytes_never_decode() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut out = Vec::new();
    let mut skips = SkipStats::new();
    for i in 0..2000u64 {
        let len = if i % 2 == 0 {
            DATA_PACKET_SIZE
        } else {
            rng.gen_range(0..1400)
        };
        let buf: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
        decode_counting(&mut dec, &buf, &mut out, &mut skips, i);
        let _ = decode_position_packet(&buf);
    }
    assert!(out.is_empty(), "random bytes gave {} points", out.len());
    assert_eq!(skips.total(), 2000);
}

/// Flipping a bit of a structural field (block flag, factory bytes; an azimuth or timestamp
/// out of range) is always detected; flipping a bit elsewhere (range, reflectivity, an
/// azimuth that stays valid) can only change the measurement it belongs to, never panic.
/// (A flip that keeps an azimuth valid looks like a field-of-view gap: no single-packet
/// check can tell them apart.)
#[test]
fn bit_flips_in_structure_are_errors() {
    let pkts = real_data_packets();
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut skips = SkipStats::new();
    let mut out = Vec::new();
    let mut structural = 0;
    for i in 0..4000u64 {
        let mut p = pkts[rng.gen_range(0..pkts.len())].clone();
        let byte = rng.gen_range(0..DATA_PACKET_SIZE);
        let bit = rng.gen_range(0..8);
        p[byte] ^= 1 << bit;
        let in_block = byte < 1200 && byte % 100 < 4;
        let blk = byte - byte % 100;
        let flag = in_block && byte % 100 < 2;
        let bad_azimuth = in_block && u16::from_le_bytes([p[blk + 2], p[blk + 3]]) >= 36000;
        let factory = byte == 1204 || byte == 1205;
        let bad_time = packet_toh_us(&p).unwrap() >= 3_600_000_000;
        let must_fail = flag || bad_azimuth || factory || bad_time;
        let before = out.len();
        decode_counting(&mut dec, &p, &mut out, &mut skips, i);
        if must_fail {
            structural += 1;
            assert_eq!(
                out.len(),
                before,
                "flip of byte {byte} bit {bit} was not detected"
            );
        }
        out.clear();
    }
    assert!(structural > 0);
    assert!(skips.total() >= structural);
}

#[test]
fn corrupt_capture_files_are_errors_not_panics() {
    let bytes = gunzip("sample_velodyne_vlp16_gps.pcap.gz");
    // truncated mid-record
    let cut = &bytes[..bytes.len() - 300];
    let mut r = PcapReader::new(cut).unwrap();
    let mut n = 0;
    let mut err = None;
    for d in &mut r {
        match d {
            Ok(_) => n += 1,
            Err(e) => err = Some(e),
        }
    }
    assert_eq!(n, 349);
    assert!(matches!(err, Some(PcapError::Truncated { .. })), "{err:?}");
    // not a capture at all
    assert!(matches!(
        PcapReader::new(&b"hello world, this is not a pcap file"[..]),
        Err(PcapError::NotACapture)
    ));
    assert!(PcapReader::new(&b""[..]).is_err());
    // bit flips and random garbage after a valid header: no panic, bounded
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..200 {
        let mut b = bytes[..20_000].to_vec();
        for _ in 0..rng.gen_range(1..20) {
            let i = rng.gen_range(0..b.len());
            b[i] ^= 1 << rng.gen_range(0..8);
        }
        let reader = PcapReader::new(&b[..]);
        if let Ok(r) = reader {
            let mut dec = Decoder::new(DecoderConfig::default());
            let mut out = Vec::new();
            for d in r.take(10_000).flatten() {
                let _ = dec.decode(&d.payload, 0.0, &mut out);
                let _ = decode_position_packet(&d.payload);
            }
        }
    }
}

// ---- a pcapng written by hand, with traffic a Velodyne reader must skip ----

fn pad4(v: &mut Vec<u8>) {
    while v.len() & 3 != 0 {
        v.push(0);
    }
}

fn block(kind: u32, body: &[u8]) -> Vec<u8> {
    let mut b = body.to_vec();
    pad4(&mut b);
    let len = (b.len() + 12) as u32;
    let mut out = Vec::new();
    out.extend_from_slice(&kind.to_le_bytes());
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(&b);
    out.extend_from_slice(&len.to_le_bytes());
    out
}

fn pcapng(frames: &[(u64, Vec<u8>)]) -> Vec<u8> {
    let mut f = Vec::new();
    let mut shb = Vec::new();
    shb.extend_from_slice(&0x1A2B3C4Du32.to_le_bytes());
    shb.extend_from_slice(&1u16.to_le_bytes());
    shb.extend_from_slice(&0u16.to_le_bytes());
    shb.extend_from_slice(&(-1i64).to_le_bytes());
    f.extend(block(0x0A0D0D0A, &shb));
    let mut idb = Vec::new();
    idb.extend_from_slice(&1u16.to_le_bytes()); // Ethernet
    idb.extend_from_slice(&0u16.to_le_bytes());
    idb.extend_from_slice(&0u32.to_le_bytes());
    // option if_tsresol = 9 (nanoseconds), then end of options
    idb.extend_from_slice(&9u16.to_le_bytes());
    idb.extend_from_slice(&1u16.to_le_bytes());
    idb.extend_from_slice(&[9, 0, 0, 0]);
    idb.extend_from_slice(&[0, 0, 0, 0]);
    f.extend(block(1, &idb));
    for (ns, data) in frames {
        let mut epb = Vec::new();
        epb.extend_from_slice(&0u32.to_le_bytes());
        epb.extend_from_slice(&((ns >> 32) as u32).to_le_bytes());
        epb.extend_from_slice(&(*ns as u32).to_le_bytes());
        epb.extend_from_slice(&(data.len() as u32).to_le_bytes());
        epb.extend_from_slice(&(data.len() as u32).to_le_bytes());
        epb.extend_from_slice(data);
        f.extend(block(6, &epb));
    }
    f
}

fn udp_frame(vlan: bool, sport: u16, dport: u16, payload: &[u8]) -> Vec<u8> {
    let b = PacketBuilder::ethernet2([1, 2, 3, 4, 5, 6], [7, 8, 9, 10, 11, 12]);
    let mut out = Vec::new();
    if vlan {
        b.single_vlan(42.try_into().unwrap())
            .ipv4([192, 168, 1, 201], [255, 255, 255, 255], 64)
            .udp(sport, dport)
            .write(&mut out, payload)
            .unwrap();
    } else {
        b.ipv4([192, 168, 1, 201], [255, 255, 255, 255], 64)
            .udp(sport, dport)
            .write(&mut out, payload)
            .unwrap();
    }
    out
}

#[test]
fn pcapng_with_vlan_fragments_and_foreign_traffic() {
    let pkt = real_data_packets().remove(0);
    let pos = encode_position_packet(
        5,
        PpsStatus::Locked,
        "$GPRMC,000000.00,V,,,,,,,010120,,,N*4E",
    )
    .unwrap();
    let t0 = 1_700_000_000_123_456_789u64;
    let mut frames = vec![
        (t0, udp_frame(false, 2368, 2368, &pkt)),
        (t0 + 1, udp_frame(true, 2368, 2368, &pkt)),
        (t0 + 2, udp_frame(false, 8308, 8308, &pos)),
        (t0 + 3, udp_frame(false, 5000, 5000, &[])),
        (t0 + 4, udp_frame(false, 5000, 5000, &[1, 2, 3])),
    ];
    // a TCP segment
    let mut tcp = Vec::new();
    PacketBuilder::ethernet2([1; 6], [2; 6])
        .ipv4([10, 0, 0, 1], [10, 0, 0, 2], 64)
        .tcp(80, 1234, 1, 1000)
        .write(&mut tcp, b"GET /")
        .unwrap();
    frames.push((t0 + 5, tcp));
    // an IPv4 fragment: the datagram frame with "more fragments" set
    let mut frag = udp_frame(false, 2368, 2368, &pkt[..600]);
    frag[14 + 6] |= 0x20;
    let ck = {
        frag[14 + 10] = 0;
        frag[14 + 11] = 0;
        let h = &frag[14..34];
        let mut s: u32 = h
            .chunks(2)
            .map(|c| u16::from_be_bytes([c[0], c[1]]) as u32)
            .sum();
        while s > 0xFFFF {
            s = (s & 0xFFFF) + (s >> 16);
        }
        !(s as u16)
    };
    frag[14 + 10..14 + 12].copy_from_slice(&ck.to_be_bytes());
    frames.push((t0 + 6, frag));
    // an ARP-like non-IP frame
    let mut arp = vec![0xFF; 12];
    arp.extend_from_slice(&[0x08, 0x06]);
    arp.extend_from_slice(&[0; 28]);
    frames.push((t0 + 7, arp));
    let file = pcapng(&frames);

    let mut r = PcapReader::new(&file[..]).unwrap().velodyne_only();
    let got: Vec<Datagram> = (&mut r).map(|d| d.unwrap()).collect();
    assert_eq!(got.len(), 3);
    assert_eq!(got[0].time, HostTime(t0 as i64));
    assert_eq!(got[1].time, HostTime(t0 as i64 + 1));
    assert_eq!(got[0].payload, pkt);
    assert_eq!(got[1].payload, pkt, "VLAN-tagged frame");
    assert_eq!(got[2].payload, pos.to_vec());
    assert_eq!((got[2].src_port, got[2].dst_port), (8308, 8308));
    assert_eq!(got[0].src.to_string(), "192.168.1.201");
    let s = r.skip_stats();
    assert_eq!(s.count("zero_length_udp"), 1);
    assert_eq!(s.count("odd_size_udp"), 1);
    assert_eq!(s.count("ip_fragment"), 1);
    assert_eq!(s.count("not_udp"), 2, "{s:?}");
    assert_eq!(s.total(), 5);
    assert_eq!(r.frames(), 8);
    // without the Velodyne filter the 3-byte datagram is yielded
    let all = PcapReader::new(&file[..])
        .unwrap()
        .filter_map(Result::ok)
        .count();
    assert_eq!(all, 4);
}

#[test]
fn udp_source_on_loopback() {
    let cfg = UdpConfig {
        bind: "127.0.0.1".parse().unwrap(),
        data_port: 0,
        position_port: Some(0),
        queue: 64,
    };
    let src = UdpSource::bind(&cfg).unwrap();
    let [data_addr, pos_addr] = [src.local_addrs()[0], src.local_addrs()[1]];
    let pkt = real_data_packets().remove(0);
    let pos = encode_position_packet(77, PpsStatus::Absent, "").unwrap();
    let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let before = HostTime::now();
    tx.send_to(&pkt, data_addr).unwrap();
    tx.send_to(&pos, pos_addr).unwrap();
    let mut got = Vec::new();
    for _ in 0..100 {
        if let Some(d) = src.recv_timeout(Duration::from_millis(50)).unwrap() {
            got.push(d);
        }
        if got.len() == 2 {
            break;
        }
    }
    let after = HostTime::now();
    assert_eq!(got.len(), 2);
    got.sort_by_key(|d| d.payload.len());
    assert_eq!(got[0].payload, pos.to_vec());
    assert_eq!(got[0].dst_port, pos_addr.port());
    assert_eq!(got[1].payload, pkt);
    assert_eq!(got[1].dst_port, data_addr.port());
    for d in &got {
        assert!(d.time >= before && d.time <= after);
    }
    assert!(src
        .recv_timeout(Duration::from_millis(10))
        .unwrap()
        .is_none());
    drop(src);
}

/// Azimuth interpolation across a field-of-view gap: blocks 0–5 step 0.40° (a 10 Hz sensor),
/// then the sensor skips 60° of its rotation. The firings of block 5 must be interpolated
/// with the measured 0.40° per 110.592 µs, not with the packet-wide average that includes the
/// gap (velodyne-decoder: (az[11] − az[0]) / (11 · 110.592 µs) ≈ 5.8° per block).
#[test]
fn fov_gap_uses_measured_rate() {
    let mut blocks = [EncodeBlock::uniform(0.0, 10.0, 50); 12];
    for (i, b) in blocks.iter_mut().enumerate() {
        b.azimuth_deg = if i < 6 {
            100.0 + 0.4 * i as f64
        } else {
            160.0 + 0.4 * i as f64
        };
    }
    let bytes = encode_data_packet(&blocks, 1000, ReturnMode::Strongest, MODEL_VLP16).unwrap();
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut pts = Vec::new();
    let info = dec.decode(&bytes, 0.0, &mut pts).unwrap();
    assert!(info.rate_measured);
    // 0.40° per 110.592 µs
    assert!(
        (info.rate_deg_per_s - 0.4 / 110.592e-6).abs() < 1.0,
        "{}",
        info.rate_deg_per_s
    );
    for b in 0..12 {
        for ch in 0..32 {
            let p = &pts[b * 32 + ch];
            let t_us = 55.296 * (ch / 16) as f64 + 2.304 * (ch % 16) as f64;
            let expect = blocks[b].azimuth_deg + 0.4 * t_us / 110.592;
            assert!(
                (p.azimuth as f64 - expect).abs() < 1e-3,
                "block {b} ch {ch}: {} vs {expect}",
                p.azimuth
            );
        }
    }
    // the 359.99° → 0° wrap is an ordinary step
    let mut blocks = [EncodeBlock::uniform(0.0, 10.0, 50); 12];
    for (i, b) in blocks.iter_mut().enumerate() {
        b.azimuth_deg = (358.0 + 0.4 * i as f64) % 360.0;
    }
    let bytes = encode_data_packet(&blocks, 1000, ReturnMode::Strongest, MODEL_VLP16).unwrap();
    pts.clear();
    let info = dec.decode(&bytes, 0.0, &mut pts).unwrap();
    assert!((info.rate_deg_per_s - 0.4 / 110.592e-6).abs() < 1.0);
    assert!(pts.iter().all(|p| (0.0..360.0).contains(&p.azimuth)));
    // a packet whose every step is a gap carries over the previous rate
    let mut blocks = [EncodeBlock::uniform(0.0, 10.0, 50); 12];
    for (i, b) in blocks.iter_mut().enumerate() {
        b.azimuth_deg = (5.0 * i as f64) % 360.0;
    }
    let bytes = encode_data_packet(&blocks, 1000, ReturnMode::Strongest, MODEL_VLP16).unwrap();
    let info2 = dec.decode(&bytes, 0.0, &mut pts).unwrap();
    assert!(!info2.rate_measured);
    assert_eq!(info2.rate_deg_per_s, info.rate_deg_per_s);
}

#[test]
fn dual_mode_rules() {
    let mut blocks = [EncodeBlock::uniform(0.0, 0.0, 0); 12];
    for (i, b) in blocks.iter_mut().enumerate() {
        b.azimuth_deg = 10.0 + 0.4 * (i / 2) as f64;
    }
    // pair 0, laser 0: last 20 m, strongest 10 m → two points; laser 1: equal → one "both";
    // laser 2: only a last echo; laser 3: nothing
    blocks[0].channels[0] = EncodeChannel {
        distance_m: 20.0,
        reflectivity: 5,
    };
    blocks[1].channels[0] = EncodeChannel {
        distance_m: 10.0,
        reflectivity: 90,
    };
    blocks[0].channels[1] = EncodeChannel {
        distance_m: 7.0,
        reflectivity: 30,
    };
    blocks[1].channels[1] = EncodeChannel {
        distance_m: 7.0,
        reflectivity: 30,
    };
    blocks[0].channels[2] = EncodeChannel {
        distance_m: 3.0,
        reflectivity: 1,
    };
    let bytes = encode_data_packet(&blocks, 0, ReturnMode::Dual, MODEL_VLP16).unwrap();
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut pts = Vec::new();
    let info = dec.decode(&bytes, 0.0, &mut pts).unwrap();
    use lidarnav_core::ReturnType as R;
    let got: Vec<(u8, f32, R, u8)> = pts
        .iter()
        .map(|p| {
            (
                p.laser_id,
                (p.distance * 1000.0).round(),
                p.return_type,
                p.intensity,
            )
        })
        .collect();
    assert_eq!(
        got,
        vec![
            (0, 20000.0, R::Last, 5),
            (0, 10000.0, R::Strongest, 90),
            (1, 7000.0, R::Both, 30),
            (2, 3000.0, R::Last, 1)
        ]
    );
    assert_eq!(info.no_return, 6 * 32 - 3);
    // the pair shares a time: laser 0 of pair 0 fires at the packet time
    assert_eq!(pts[0].time, pts[1].time);
    // mismatched pair azimuths are an error
    let mut bad = bytes;
    bad[103] ^= 0x01;
    assert!(matches!(
        dec.decode(&bad, 0.0, &mut pts),
        Err(PacketError::DualAzimuthMismatch { even: 0, .. })
    ));
}
