//! Bad input: bit flips, truncation, random bytes, false sync pairs. No panic, no wrong
//! packet, every intact packet recovered, every skipped byte counted.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lidarnav_mip::{Framer, MipParser};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;

const BIN: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../test-data/mip/mip_data.bin"
);

/// `(offset, wire bytes)` of the packets of `bytes` pushed in chunks, then finished.
fn packets(bytes: &[u8], chunk: usize) -> (Vec<(u64, Vec<u8>)>, Framer) {
    let mut f = Framer::new();
    let mut out = Vec::new();
    for c in bytes.chunks(chunk.max(1)) {
        f.push(c);
        while let Some(p) = f.next_packet() {
            out.push((p.offset, p.to_bytes()));
        }
    }
    f.finish();
    while let Some(p) = f.next_packet() {
        out.push((p.offset, p.to_bytes()));
    }
    (out, f)
}

fn accounted(len: usize, got: &[(u64, Vec<u8>)], f: &Framer) {
    let inside: usize = got.iter().map(|(_, b)| b.len()).sum();
    assert_eq!(
        inside as u64 + f.skips().count("garbage_bytes"),
        len as u64,
        "every byte is in a packet or counted: {:?}",
        f.skips()
    );
}

#[test]
fn bit_flips_lose_only_the_packets_they_touch() {
    let clean = std::fs::read(BIN).unwrap();
    let (reference, _) = packets(&clean, 1 << 20);
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let mut bad = clean.clone();
    let mut flipped = Vec::new();
    // At most one flipped byte per packet: Fletcher-16 misses some double errors (module docs).
    for k in 0..400 {
        let i = k * 900 + rng.gen_range(0..600);
        bad[i] ^= 1 << rng.gen_range(0..8);
        flipped.push(i as u64);
    }
    let (got, f) = packets(&bad, 777);
    let by_off: BTreeMap<u64, &Vec<u8>> = got.iter().map(|(o, b)| (*o, b)).collect();
    let ref_map: BTreeMap<u64, &Vec<u8>> = reference.iter().map(|(o, b)| (*o, b)).collect();
    let mut intact = 0;
    for (o, b) in &reference {
        let end = o + b.len() as u64;
        if flipped.iter().all(|&i| i < *o || i >= end) {
            intact += 1;
            assert_eq!(by_off.get(o), Some(&b), "intact packet at {o} lost");
        }
    }
    for (o, b) in &got {
        assert_eq!(
            ref_map.get(o),
            Some(&b),
            "packet at {o} is not a real packet"
        );
    }
    assert_eq!(got.len(), intact);
    assert!(f.skips().count("bad_checksum") > 0);
    accounted(bad.len(), &got, &f);
    // The full parser does not panic on it either and reports the same skips.
    let mut p = MipParser::new();
    let n = p.push_and_collect(&bad).len();
    p.finish();
    let n = n + std::iter::from_fn(|| p.next_packet()).count();
    assert_eq!(n, got.len());
    assert_eq!(
        p.skips().count("bad_checksum"),
        f.skips().count("bad_checksum")
    );
}

#[test]
fn false_sync_with_long_length_hides_no_packet() {
    let clean = std::fs::read(BIN).unwrap();
    let (reference, _) = packets(&clean, 1 << 20);
    let mut bad = Vec::new();
    let mut inserted = 0u64;
    let mut last = 0usize;
    for (k, (o, _)) in reference.iter().enumerate() {
        let o = *o as usize;
        bad.extend_from_slice(&clean[last..o]);
        if k % 5 == 0 && o + 300 < clean.len() {
            bad.extend_from_slice(&[0x75, 0x65, 0x80, 0xff]);
            inserted += 1;
        }
        last = o;
    }
    bad.extend_from_slice(&clean[last..]);
    let (got, f) = packets(&bad, 500);
    assert_eq!(got.len(), reference.len());
    for (g, r) in got.iter().zip(&reference) {
        assert_eq!(g.1, r.1);
    }
    // Each false sync is refused once: by its checksum or, when that passes by chance (it does
    // once here), by its field layout.
    assert_eq!(
        f.skips().count("bad_checksum") + f.skips().count("bad_fields"),
        inserted
    );
    assert_eq!(f.skips().count("garbage_bytes"), inserted * 4);
    accounted(bad.len(), &got, &f);
}

#[test]
fn truncated_streams_give_the_complete_packets_and_count_the_rest() {
    let clean = std::fs::read(BIN).unwrap();
    let clean = &clean[..40_000];
    let (reference, _) = packets(clean, 1 << 20);
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    for _ in 0..40 {
        let cut = rng.gen_range(0..clean.len());
        let (got, f) = packets(&clean[..cut], 61);
        let want: Vec<_> = reference
            .iter()
            .filter(|(o, b)| o + b.len() as u64 <= cut as u64)
            .collect();
        assert_eq!(got.len(), want.len(), "cut at {cut}");
        let at_boundary = want
            .last()
            .map_or(cut == 0, |(o, b)| o + b.len() as u64 == cut as u64);
        assert_eq!(
            f.skips().is_empty(),
            at_boundary,
            "cut at {cut}: {:?}",
            f.skips()
        );
        accounted(cut, &got, &f);
    }
}

#[test]
fn random_bytes_do_not_panic_and_are_all_counted() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let mut bytes = vec![0u8; 256 * 1024];
    rng.fill(&mut bytes[..]);
    for i in (0..bytes.len()).step_by(40) {
        bytes[i] = 0x75;
        bytes[i + 1] = 0x65;
    }
    let mut p = MipParser::new();
    let mut n = 0;
    for c in bytes.chunks(4096) {
        n += p.push_and_collect(c).len();
    }
    p.finish();
    n += std::iter::from_fn(|| p.next_packet()).count();
    let s = p.skips();
    assert!(s.count("bad_checksum") > 1000, "{s:?}");
    assert!(n < 10, "{n} random packets");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn any_bytes_any_chunking_is_accounted(bytes in proptest::collection::vec(any::<u8>(), 0..3000),
                                           chunk in 1usize..400) {
        let (got, f) = packets(&bytes, chunk);
        accounted(bytes.len(), &got, &f);
        // The record layer never panics on whatever the framer lets through.
        let mut p = MipParser::new();
        p.push(&bytes);
        p.finish();
        while p.next_packet().is_some() {}
    }

    #[test]
    fn chunking_does_not_change_the_result(chunk in 1usize..2000) {
        let clean = std::fs::read(BIN).unwrap();
        let clean = &clean[..30_000];
        let (one, _) = packets(clean, 1 << 20);
        let (many, f) = packets(clean, chunk);
        prop_assert_eq!(one, many);
        prop_assert!(f.skips().is_empty());
    }
}

/// A reader that hands out at most 5 bytes a call and times out every third call, like a
/// serial port with a read timeout.
struct Trickle {
    data: Vec<u8>,
    pos: usize,
    calls: usize,
}

impl std::io::Read for Trickle {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.calls += 1;
        if self.calls.is_multiple_of(3) {
            return Err(std::io::ErrorKind::TimedOut.into());
        }
        let n = buf.len().min(5).min(self.data.len() - self.pos);
        buf[..n].copy_from_slice(&self.data[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

#[test]
fn reader_over_a_trickling_stream_gives_every_packet() {
    let data = std::fs::read(BIN).unwrap()[..20_000].to_vec();
    let (reference, _) = packets(&data, 1 << 20);
    let r = lidarnav_mip::MipReader::new(Trickle {
        data,
        pos: 0,
        calls: 0,
    });
    let got: Vec<u64> = r.map(|m| m.unwrap().offset).collect();
    let want: Vec<u64> = reference.iter().map(|p| p.0).collect();
    assert_eq!(got, want);
}

#[test]
fn reader_reports_io_errors_and_stops() {
    struct Broken;
    impl std::io::Read for Broken {
        fn read(&mut self, _: &mut [u8]) -> std::io::Result<usize> {
            Err(std::io::Error::other("unplugged"))
        }
    }
    let mut r = lidarnav_mip::MipReader::new(Broken);
    assert!(matches!(r.next(), Some(Err(e)) if e.to_string() == "unplugged"));
    assert!(r.next().is_none());
}
