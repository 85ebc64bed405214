//! Reading MCAP files written by the official Python `mcap` writer (test-data/mcap, see its
//! PROVENANCE.md), our own round trip, and cut files.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_core::HostTime;
use lidarnav_record::{McapReader, RecordWriter, Stream, WriterOptions};
use std::io::Cursor;

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/mcap/");

#[derive(Debug, PartialEq)]
struct Expected {
    topic: String,
    encoding: String,
    log_time: i64,
    sequence: u32,
    data: Vec<u8>,
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn expected() -> Vec<Expected> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{DIR}expected.json")).unwrap())
            .unwrap();
    v["messages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| Expected {
            topic: m["topic"].as_str().unwrap().into(),
            encoding: m["encoding"].as_str().unwrap().into(),
            log_time: m["log_time"].as_i64().unwrap(),
            sequence: m["sequence"].as_u64().unwrap() as u32,
            data: hex(m["data_hex"].as_str().unwrap()),
        })
        .collect()
}

fn read_all(bytes: &[u8]) -> (Vec<Expected>, lidarnav_record::ReadReport) {
    let mut r = McapReader::new(Cursor::new(bytes.to_vec())).unwrap();
    let mut out = Vec::new();
    while let Some(m) = r.next_message() {
        let m = m.unwrap();
        out.push(Expected {
            topic: m.channel.topic.clone(),
            encoding: m.channel.message_encoding.clone(),
            log_time: m.log_time.as_nanos(),
            sequence: m.sequence,
            data: m.data,
        });
    }
    (out, r.report().clone())
}

const FIXTURES: [&str; 7] = [
    "py_chunked_zstd.mcap",
    "py_chunked_lz4.mcap",
    "py_chunked_uncompressed.mcap",
    "py_unchunked.mcap",
    "py_chunked_zstd_no_summary.mcap",
    "py_unchunked_no_summary.mcap",
    "py_out_of_order.mcap",
];

#[test]
fn python_written_files_read_exactly() {
    let want = expected();
    assert!(want.len() > 60);
    for name in FIXTURES {
        let bytes = std::fs::read(format!("{DIR}{name}")).unwrap();
        let (got, report) = read_all(&bytes);
        assert!(report.complete, "{name}: {report:?}");
        assert_eq!(report.loss, None, "{name}");
        assert_eq!(report.out_of_order, 0, "{name}");
        assert!(report.skipped.counts.is_empty(), "{name}");
        assert_eq!(got.len(), want.len(), "{name}");
        for (g, w) in got.iter().zip(&want) {
            let at = format!("{name}: {} at {}", w.topic, w.log_time);
            assert_eq!(
                (&g.topic, &g.encoding, g.log_time),
                (&w.topic, &w.encoding, w.log_time),
                "{at}"
            );
            assert!(g.data == w.data, "{at}: data differs");
            // the out-of-order fixture numbers messages in the order they were written
            if name != "py_out_of_order.mcap" {
                assert_eq!(g.sequence, w.sequence, "{at}");
            }
        }
    }
}

#[test]
fn json_channels_decode_and_raw_iterator_skips_them() {
    let bytes = std::fs::read(format!("{DIR}py_chunked_zstd.mcap")).unwrap();
    let mut r = McapReader::new(Cursor::new(bytes.clone())).unwrap();
    let mut json = Vec::new();
    while let Some(m) = r.next_message() {
        let m = m.unwrap();
        if m.is_json() {
            let (name, enc, _) = m.channel.schema.clone().unwrap();
            assert_eq!(
                (name.as_str(), enc.as_str()),
                ("lidarnav.test.Truth", "jsonschema")
            );
            let v: serde_json::Value = m.json().unwrap();
            json.push(v["i"].as_i64().unwrap());
        }
    }
    assert_eq!(json, [0, 10, 20, 30]);
    let raw: Vec<_> = McapReader::new(Cursor::new(bytes))
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    let want = expected();
    let want_raw: Vec<_> = want.iter().filter(|w| w.encoding != "json").collect();
    assert_eq!(raw.len(), want_raw.len());
    for (g, w) in raw.iter().zip(want_raw) {
        assert_eq!(g.stream, Stream::from_topic(&w.topic));
        assert_eq!(g.log_time, HostTime(w.log_time));
        assert_eq!(g.data, w.data);
    }
}

/// Our writer, with small chunks so a cut lands in many places.
type Sent = Vec<(Stream, i64, Vec<u8>)>;

fn small_recording() -> (Vec<u8>, Sent) {
    let opts = WriterOptions {
        max_chunk_bytes: 2048,
        ..Default::default()
    };
    let mut w = RecordWriter::new(Cursor::new(Vec::new()), opts).unwrap();
    let mut sent = Vec::new();
    for i in 0..60i64 {
        let (s, n) = match i % 3 {
            0 => (Stream::VlpData, 300),
            1 => (Stream::Mip, 1 + (i as usize * 7) % 50),
            _ => (Stream::Sbp, 20),
        };
        let data: Vec<u8> = (0..n).map(|k| (i as usize * 31 + k) as u8).collect();
        let t = 1_700_000_000_000_000_000 + i * 1_000_000;
        w.write_raw(&s, HostTime(t), &data).unwrap();
        sent.push((s, t, data));
    }
    w.write_json(
        "/sim/truth",
        "lidarnav.Truth",
        HostTime(1_700_000_000_000_000_000),
        &serde_json::json!({"a": 1}),
    )
    .unwrap();
    (w.into_inner().unwrap().into_inner(), sent)
}

#[test]
fn round_trip_of_our_writer() {
    let (bytes, sent) = small_recording();
    let mut r = McapReader::new(Cursor::new(bytes)).unwrap();
    let got: Vec<_> = r.by_ref().map(|m| m.unwrap()).collect();
    assert!(r.report().complete);
    assert!(r.report().chunks > 3, "{:?}", r.report());
    assert_eq!(got.len(), sent.len());
    for (g, (s, t, d)) in got.iter().zip(&sent) {
        assert_eq!((&g.stream, g.log_time.as_nanos(), &g.data), (s, *t, d));
    }
}

#[test]
fn cut_at_every_offset_gives_the_complete_prefix() {
    let (bytes, sent) = small_recording();
    let mut last = 0;
    for cut in 0..bytes.len() {
        let mut r = McapReader::new(Cursor::new(bytes[..cut].to_vec())).unwrap();
        let got: Vec<_> = r.by_ref().map(|m| m.unwrap()).collect();
        // a prefix of what was written, in order
        assert!(got.len() <= sent.len());
        for (g, (s, t, d)) in got.iter().zip(&sent) {
            assert_eq!(
                (&g.stream, g.log_time.as_nanos(), &g.data),
                (s, *t, d),
                "cut {cut}"
            );
        }
        // never fewer messages from a longer prefix
        assert!(got.len() >= last, "cut {cut}: {} < {last}", got.len());
        last = got.len();
        let loss = r
            .report()
            .loss
            .clone()
            .expect("a cut file reports its loss");
        assert!(loss.complete_bytes <= cut as u64);
        assert_eq!(
            loss.complete_bytes + loss.lost_bytes,
            cut as u64,
            "cut {cut}"
        );
    }
    // only the messages of the open chunk (at most 2 KiB + one message) were lost at the
    // last cut before the summary
    assert!(last >= sent.len() - 10, "{last}");
}

#[test]
fn cut_python_files_never_panic() {
    for name in FIXTURES {
        let bytes = std::fs::read(format!("{DIR}{name}")).unwrap();
        let want = expected();
        for cut in (0..bytes.len()).step_by(97) {
            let (got, report) = read_all(&bytes[..cut]);
            assert!(report.loss.is_some(), "{name} cut {cut}");
            if name != "py_out_of_order.mcap" {
                for (g, w) in got.iter().zip(&want) {
                    assert!(
                        g == w,
                        "{name} cut {cut}: {} at {} differs",
                        w.topic,
                        w.log_time
                    );
                }
            }
        }
    }
}

#[test]
fn corrupt_chunk_is_skipped_and_counted() {
    let (mut bytes, sent) = small_recording();
    // flip a byte in the middle of the first chunk's compressed data
    // after the magic, the header record (opcode, u64 length, body), then the first chunk
    assert_eq!(bytes[8], 0x01);
    let len = u64::from_le_bytes(bytes[9..17].try_into().unwrap()) as usize;
    let pos = 17 + len;
    assert_eq!(bytes[pos], 0x06);
    bytes[pos + 120] ^= 0xff;
    let mut r = McapReader::new(Cursor::new(bytes)).unwrap();
    let got: Vec<_> = r.by_ref().map(|m| m.unwrap()).collect();
    assert!(got.len() < sent.len());
    assert_eq!(r.report().skipped.counts.get("bad_chunk"), Some(&1));
    // everything delivered is exactly what was written
    for g in &got {
        assert!(sent
            .iter()
            .any(|(s, t, d)| (&g.stream, g.log_time.as_nanos(), &g.data) == (s, *t, d)));
    }
}

#[test]
fn not_mcap_is_an_error() {
    assert!(McapReader::new(Cursor::new(b"PCAPFILE--------".to_vec())).is_err());
    // an empty file is a cut file: no messages, a loss
    let mut r = McapReader::new(Cursor::new(Vec::new())).unwrap();
    assert!(r.next().is_none());
    assert!(r.report().loss.is_some());
}

#[test]
fn a_crashed_writer_loses_at_most_the_open_chunk() {
    let path = std::env::temp_dir().join(format!("lidarnav-crash-{}.mcap", std::process::id()));
    let mut w = RecordWriter::create(&path).unwrap();
    // 0.3 s apart in log time: the 1 s bound closes a chunk every 4 messages
    for i in 0..20i64 {
        w.write_raw(
            &Stream::Sbp,
            HostTime(1_000_000_000 + i * 300_000_000),
            &[i as u8; 100],
        )
        .unwrap();
    }
    // the process dies: no finish, no drop
    std::mem::forget(w);
    let mut r = McapReader::open(&path).unwrap();
    let got: Vec<_> = r.by_ref().map(|m| m.unwrap()).collect();
    let report = r.report().clone();
    std::fs::remove_file(&path).unwrap();
    assert!(!report.complete && report.loss.is_some());
    assert!(report.chunks >= 4, "{report:?}");
    // messages 0..16 are in closed chunks; the open chunk (16..20) is lost at most
    assert!(got.len() >= 16 && got.len() < 20, "{}", got.len());
    for (i, m) in got.iter().enumerate() {
        assert_eq!(m.data, vec![i as u8; 100]);
    }
}
