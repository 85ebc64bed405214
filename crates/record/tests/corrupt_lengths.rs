//! Corrupt declared lengths (a Channel topic length of 0xFFFF_FFF0, a chunk's uncompressed
//! size of 1 TiB) in hand-built MCAP files: the reader ends with a loss or skips the chunk,
//! and never asks the allocator for a huge block (checked by a counting global allocator).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_record::McapReader;
use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Cursor;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Remembers the largest single allocation of this test binary.
struct Largest;
static LARGEST: AtomicUsize = AtomicUsize::new(0);
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        LARGEST.fetch_max(n, Ordering::Relaxed);
        unsafe { System.realloc(p, l, n) }
    }
}
#[global_allocator]
static A: Largest = Largest;

const NO_HUGE_ALLOC: usize = 64 << 20;
const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn string(s: &[u8]) -> Vec<u8> {
    let mut v = (s.len() as u32).to_le_bytes().to_vec();
    v.extend_from_slice(s);
    v
}

fn record(op: u8, body: &[u8]) -> Vec<u8> {
    let mut v = vec![op];
    v.extend((body.len() as u64).to_le_bytes());
    v.extend_from_slice(body);
    v
}

/// Channel 1, topic `/t`, schemaless, `application/octet-stream`, empty metadata; with
/// `bad_topic` its topic length says 0xFFFF_FFF0.
fn channel(bad_topic: bool) -> Vec<u8> {
    let mut b = vec![1, 0, 0, 0];
    if bad_topic {
        b.extend(0xFFFF_FFF0u32.to_le_bytes());
        b.extend(b"/t");
    } else {
        b.extend(string(b"/t"));
    }
    b.extend(string(b"application/octet-stream"));
    b.extend(0u32.to_le_bytes());
    record(0x04, &b)
}

fn message() -> Vec<u8> {
    let mut b = 1u16.to_le_bytes().to_vec();
    b.extend(0u32.to_le_bytes());
    b.extend(5u64.to_le_bytes());
    b.extend(5u64.to_le_bytes());
    b.extend(b"hello");
    record(0x05, &b)
}

fn chunk(records: &[u8], compression: &str, uncompressed_size: Option<u64>) -> Vec<u8> {
    let data = match compression {
        "" => records.to_vec(),
        "zstd" => zstd::bulk::compress(records, 3).unwrap(),
        _ => unreachable!(),
    };
    let mut b = 5u64.to_le_bytes().to_vec();
    b.extend(5u64.to_le_bytes());
    b.extend(
        uncompressed_size
            .unwrap_or(records.len() as u64)
            .to_le_bytes(),
    );
    b.extend(crc32fast::hash(records).to_le_bytes());
    b.extend(string(compression.as_bytes()));
    b.extend((data.len() as u64).to_le_bytes());
    b.extend(data);
    record(0x06, &b)
}

fn file(middle: &[u8]) -> Vec<u8> {
    let mut header = string(b"");
    header.extend(string(b"lidarnav-test"));
    let mut f = MAGIC.to_vec();
    f.extend(record(0x01, &header));
    f.extend_from_slice(middle);
    f.extend(record(0x0F, &0u32.to_le_bytes()));
    f.extend(record(0x02, &[0u8; 20]));
    f.extend_from_slice(MAGIC);
    f
}

fn read(bytes: Vec<u8>) -> (Vec<Vec<u8>>, lidarnav_record::ReadReport) {
    let mut r = McapReader::new(Cursor::new(bytes)).unwrap();
    let got = r.by_ref().map(|m| m.unwrap().data).collect();
    assert!(
        LARGEST.load(Ordering::Relaxed) < NO_HUGE_ALLOC,
        "an allocation of {} bytes",
        LARGEST.load(Ordering::Relaxed)
    );
    (got, r.report().clone())
}

fn chunked(bad_topic: bool, compression: &str) -> Vec<u8> {
    let mut recs = channel(bad_topic);
    recs.extend(message());
    file(&chunk(&recs, compression, None))
}

#[test]
fn the_hand_built_files_are_valid() {
    let mut top = channel(false);
    top.extend(message());
    for bytes in [file(&top), chunked(false, ""), chunked(false, "zstd")] {
        let (got, report) = read(bytes);
        assert_eq!(got, vec![b"hello".to_vec()]);
        assert!(report.complete, "{report:?}");
        assert!(report.skipped.counts.is_empty(), "{report:?}");
    }
}

#[test]
fn a_huge_topic_length_at_top_level_ends_reading_with_a_loss() {
    let mut top = channel(true);
    top.extend(message());
    let bytes = file(&top);
    let header_end = 8 + 9 + 4 + 4 + 13;
    let (got, report) = read(bytes);
    assert!(got.is_empty());
    let loss = report.loss.expect("the corrupt channel is a loss");
    assert!(loss.reason.contains("channel topic"), "{}", loss.reason);
    assert_eq!(loss.complete_bytes, header_end as u64);
}

#[test]
fn a_huge_topic_length_inside_a_chunk_skips_the_chunk() {
    for compression in ["", "zstd"] {
        let (got, report) = read(chunked(true, compression));
        assert!(got.is_empty(), "{compression:?}");
        assert_eq!(
            report.skipped.counts.get("bad_chunk"),
            Some(&1),
            "{compression:?}: {report:?}"
        );
        // the rest of the file is still read
        assert!(report.complete, "{compression:?}: {report:?}");
    }
}

#[test]
fn a_huge_uncompressed_chunk_size_is_refused() {
    let mut recs = channel(false);
    recs.extend(message());
    let (got, report) = read(file(&chunk(&recs, "zstd", Some(1 << 40))));
    assert!(got.is_empty());
    assert_eq!(report.skipped.counts.get("bad_chunk"), Some(&1));
    assert!(report.complete);
}

#[test]
fn a_huge_record_length_inside_a_chunk_is_refused() {
    let mut recs = channel(false);
    recs.push(0x05);
    recs.extend((1u64 << 40).to_le_bytes());
    recs.extend([0u8; 30]);
    let (got, report) = read(file(&chunk(&recs, "zstd", None)));
    assert!(got.is_empty());
    assert_eq!(report.skipped.counts.get("bad_chunk"), Some(&1));
}

#[test]
fn the_fuzzer_out_of_memory_input_is_a_loss() {
    // crates/record/fuzz artifact oom-bcdeeaa4…: a channel whose topic declares 4093640704 bytes
    let bytes = b"\x89MCAP0\r\n\x04\x0c\0\0\0\0\0\0\0\xfe\xff\xff\xa5\0\0\0\xf4\0\0\0\0\0".to_vec();
    let (got, report) = read(bytes);
    assert!(got.is_empty());
    assert!(report.loss.is_some());
}
