//! `open_source` on every kind of input.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_core::HostTime;
use lidarnav_record::{open_source, RecordWriter, SourceKind, Stream};

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("lidarnav-record-src-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// A classic little-endian µs pcap of Ethernet/IPv4/UDP frames, built by hand.
fn pcap(frames: &[(u32, u32, u16, Vec<u8>)]) -> Vec<u8> {
    let mut f = Vec::new();
    f.extend(0xa1b2c3d4u32.to_le_bytes());
    f.extend(2u16.to_le_bytes());
    f.extend(4u16.to_le_bytes());
    f.extend(0i32.to_le_bytes());
    f.extend(0u32.to_le_bytes());
    f.extend(65535u32.to_le_bytes());
    f.extend(1u32.to_le_bytes()); // Ethernet
    for (sec, usec, port, payload) in frames {
        let mut e = vec![0xffu8; 6];
        e.extend([0x60, 0x76, 0x88, 0, 0, 1]);
        e.extend([0x08, 0x00]);
        let total = 20 + 8 + payload.len();
        let mut ip = vec![
            0x45,
            0,
            (total >> 8) as u8,
            total as u8,
            0,
            0,
            0x40,
            0,
            64,
            17,
            0,
            0,
        ];
        ip.extend([192, 168, 1, 201, 255, 255, 255, 255]);
        let mut sum = 0u32;
        for c in ip.chunks(2) {
            sum += u16::from_be_bytes([c[0], c[1]]) as u32;
        }
        while sum > 0xffff {
            sum = (sum & 0xffff) + (sum >> 16);
        }
        let ck = !(sum as u16);
        ip[10] = (ck >> 8) as u8;
        ip[11] = ck as u8;
        e.extend(ip);
        let ul = 8 + payload.len();
        e.extend(2368u16.to_be_bytes());
        e.extend(port.to_be_bytes());
        e.extend((ul as u16).to_be_bytes());
        e.extend([0, 0]);
        e.extend(payload);
        f.extend(sec.to_le_bytes());
        f.extend(usec.to_le_bytes());
        f.extend((e.len() as u32).to_le_bytes());
        f.extend((e.len() as u32).to_le_bytes());
        f.extend(e);
    }
    f
}

#[test]
fn pcap_source_maps_ports_to_streams() {
    let frames = vec![
        (1_600_000_000, 5, 2368, vec![1u8; 1206]),
        (1_600_000_000, 900, 8308, vec![2u8; 512]),
        (1_600_000_001, 0, 9999, vec![3u8; 10]),
    ];
    let path = tmp("a.pcap");
    std::fs::write(&path, pcap(&frames)).unwrap();
    let mut s = open_source(&path).unwrap();
    assert_eq!(s.info().kind, SourceKind::Pcap);
    assert!(s.info().host_times);
    let got: Vec<_> = s.by_ref().map(|m| m.unwrap()).collect();
    assert_eq!(got.len(), 3);
    assert_eq!(got[0].stream, Stream::VlpData);
    assert_eq!(got[0].log_time, HostTime(1_600_000_000_000_005_000));
    assert_eq!(got[1].stream, Stream::VlpPosition);
    assert_eq!(got[2].stream, Stream::Other("/udp/9999".into()));
    assert_eq!(got[1].data, vec![2u8; 512]);
    assert!(s.loss().is_none());
    // cut inside the last record: the first two, and the loss
    let bytes = pcap(&frames);
    std::fs::write(&path, &bytes[..bytes.len() - 4]).unwrap();
    let mut s = open_source(&path).unwrap();
    let got: Vec<_> = s.by_ref().map(|m| m.unwrap()).collect();
    assert_eq!(got.len(), 2);
    assert!(s.loss().is_some());
}

#[test]
fn raw_serial_logs_keep_every_byte_in_order_without_host_time() {
    let bytes: Vec<u8> = (0..10_000u32).map(|i| (i * 7 % 256) as u8).collect();
    for (ext, stream, kind) in [
        ("sbp", Stream::Sbp, SourceKind::SbpLog),
        ("bin", Stream::Mip, SourceKind::MipLog),
        ("mip", Stream::Mip, SourceKind::MipLog),
    ] {
        let path = tmp(&format!("log.{ext}"));
        std::fs::write(&path, &bytes).unwrap();
        let mut s = open_source(&path).unwrap();
        assert_eq!(s.info().kind, kind);
        assert!(!s.info().host_times);
        let mut all = Vec::new();
        for m in s.by_ref() {
            let m = m.unwrap();
            assert_eq!(m.stream, stream);
            assert_eq!(m.log_time, HostTime(0));
            all.extend(m.data);
        }
        assert_eq!(all, bytes, "{ext}");
    }
}

#[test]
fn mcap_source_and_unknown_extension() {
    let path = tmp("r.mcap");
    let mut w = RecordWriter::create(&path).unwrap();
    w.write_raw(&Stream::Mip, HostTime(20), b"b").unwrap();
    w.write_raw(&Stream::Sbp, HostTime(10), b"a").unwrap();
    w.flush().unwrap();
    w.write_raw(&Stream::Mavlink, HostTime(30), b"c").unwrap();
    w.finish().unwrap();
    assert!(matches!(
        w.write_raw(&Stream::Sbp, HostTime(40), b"x"),
        Err(lidarnav_record::RecordError::Finished)
    ));
    let s = open_source(&path).unwrap();
    assert_eq!(s.info().kind, SourceKind::Mcap);
    let got: Vec<_> = s.map(|m| m.unwrap()).collect();
    let order: Vec<_> = got
        .iter()
        .map(|m| (m.stream.clone(), m.log_time.0))
        .collect();
    assert_eq!(
        order,
        [(Stream::Sbp, 10), (Stream::Mip, 20), (Stream::Mavlink, 30)]
    );
    assert!(open_source(tmp("x.txt")).is_err());
    assert!(open_source(tmp("does-not-exist.mcap")).is_err());
    assert!(RecordWriter::create(&path)
        .unwrap()
        .write_raw(&Stream::Sbp, HostTime(-1), b"")
        .is_err());
}

const TEST_DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/");

/// The real SBP and MIP logs and an MCAP and a pcap, each under every name: the content
/// decides, the extension does not.
#[test]
fn real_files_are_recognised_by_content_whatever_their_name() {
    use lidarnav_record::{detect, open_source_as, Basis};
    let sbp = std::fs::read(format!("{TEST_DATA}sbp/piksi_v2_20150423-154336.sbp")).unwrap();
    let mip = std::fs::read(format!("{TEST_DATA}mip/mip_data.bin")).unwrap();
    let mcap = std::fs::read(format!("{TEST_DATA}mcap/py_chunked_zstd.mcap")).unwrap();
    let cap = pcap(&[(1_600_000_000, 5, 2368, vec![1u8; 1206])]);
    for (bytes, kind) in [
        (&sbp, SourceKind::SbpLog),
        (&mip, SourceKind::MipLog),
        (&mcap, SourceKind::Mcap),
        (&cap, SourceKind::Pcap),
    ] {
        for name in ["f.bin", "f.sbp", "f.mip", "f", "f.mcap", "f.pcap", "f.txt"] {
            let path = tmp(&format!("{}-{name}", kind.short_name()));
            std::fs::write(&path, bytes).unwrap();
            let d = detect(&path, None).unwrap();
            assert_eq!((d.kind, d.basis), (kind, Basis::Content), "{name}");
            let ext_kind = path
                .extension()
                .and_then(|e| e.to_str())
                .and_then(SourceKind::from_extension);
            // a disagreeing extension is noted, naming both kinds; an agreeing or unknown one not
            let notes = d.notes();
            match ext_kind {
                Some(e) if e != kind => {
                    assert_eq!(notes.len(), 1, "{name}: {notes:?}");
                    assert!(notes[0].contains(&e.to_string()), "{}", notes[0]);
                    assert!(notes[0].contains(&kind.to_string()), "{}", notes[0]);
                }
                _ => assert!(notes.is_empty(), "{name}: {notes:?}"),
            }
            let (s, _) = open_source_as(&path, None).unwrap();
            assert_eq!(s.info().kind, kind, "{name}");
            let n = s.inspect(|m| assert!(m.is_ok(), "{name}")).count();
            assert!(n > 0, "{name}");
        }
    }
}

#[test]
fn forced_format_and_unrecognised_files() {
    use lidarnav_record::{detect, Basis};
    let path = tmp("forced.sbp");
    std::fs::write(&path, b"\x89not mcap, not pcap, not serial frames").unwrap();
    let d = detect(&path, Some(SourceKind::MipLog)).unwrap();
    assert_eq!((d.kind, d.basis), (SourceKind::MipLog, Basis::Forced));
    // content unknown, serial extension: the extension decides, and that is said
    let d = detect(&path, None).unwrap();
    assert_eq!((d.kind, d.basis), (SourceKind::SbpLog, Basis::Extension));
    assert_eq!(d.notes().len(), 1);
    // content unknown, magic-format extension: an error naming the file and what it starts with
    let path = tmp("garbage.pcap");
    std::fs::write(&path, b"garbage garbage garbage\n").unwrap();
    let e = match open_source(&path) {
        Err(e) => e,
        Ok(_) => panic!("garbage opened"),
    };
    let msg = chain(&e);
    let chain = msg;
    assert!(chain.contains("garbage.pcap"), "{chain}");
    assert!(chain.contains("not a pcap/pcapng capture"), "{chain}");
    assert!(chain.contains("67 61 72 62"), "{chain}");
    assert_eq!(chain.matches("pcap/pcapng capture").count(), 1, "{chain}");
    // a missing file: the path and the OS error, each once
    let e = match open_source(tmp("missing.pcap")) {
        Err(e) => e,
        Ok(_) => panic!("missing file opened"),
    };
    let chain = lidarnav_core::error_chain(&e);
    assert_eq!(chain.matches("No such file").count(), 1, "{chain}");
    assert_eq!(chain.matches("missing.pcap").count(), 1, "{chain}");
}

/// The error chain as the binary prints it.
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut c = e.source();
    while let Some(x) = c {
        s += ": ";
        s += &x.to_string();
        c = x.source();
    }
    s
}
