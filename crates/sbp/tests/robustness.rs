//! Bad input: bit flips, truncation, random bytes, false preambles. No panic, no wrong frame,
//! every intact frame recovered, every skipped byte counted.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lidarnav_sbp::{Framer, RawFrame, SbpParser};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/sbp/");

fn file(name: &str) -> Vec<u8> {
    std::fs::read(format!("{DIR}{name}")).unwrap()
}

/// Frames of `bytes` pushed in chunks of `chunk`, then finished.
fn frames(bytes: &[u8], chunk: usize) -> (Vec<RawFrame>, Framer) {
    let mut f = Framer::new();
    let mut out = Vec::new();
    for c in bytes.chunks(chunk.max(1)) {
        f.push(c);
        while let Some(x) = f.next_frame() {
            out.push(x.to_owned());
        }
    }
    f.finish();
    while let Some(x) = f.next_frame() {
        out.push(x.to_owned());
    }
    (out, f)
}

fn accounted(bytes: usize, fr: &[RawFrame], f: &Framer) {
    let in_frames: usize = fr.iter().map(|x| x.payload.len() + 8).sum();
    assert_eq!(
        in_frames as u64 + f.skips().count("garbage_bytes"),
        bytes as u64,
        "every byte is in a frame or counted as skipped: {:?}",
        f.skips()
    );
}

#[test]
fn bit_flips_lose_only_the_frames_they_touch() {
    let clean = file("roundtrip.sbp");
    let (reference, _) = frames(&clean, 1 << 20);
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let mut bad = clean.clone();
    let mut flipped = Vec::new();
    for _ in 0..300 {
        let i = rng.gen_range(0..bad.len());
        bad[i] ^= 1 << rng.gen_range(0..8);
        flipped.push(i as u64);
    }
    let (got, f) = frames(&bad, 1000);
    let by_off: BTreeMap<u64, &RawFrame> = got.iter().map(|x| (x.offset, x)).collect();
    let mut intact = 0;
    for r in &reference {
        let end = r.offset + r.payload.len() as u64 + 8;
        if flipped.iter().all(|&i| i < r.offset || i >= end) {
            intact += 1;
            assert_eq!(
                by_off.get(&r.offset),
                Some(&r),
                "intact frame at {} lost",
                r.offset
            );
        }
    }
    // Nothing but real frames comes out.
    let ref_set: BTreeMap<u64, &RawFrame> = reference.iter().map(|x| (x.offset, x)).collect();
    for g in &got {
        assert_eq!(
            ref_set.get(&g.offset),
            Some(&g),
            "frame at {} is not a real frame",
            g.offset
        );
    }
    assert_eq!(got.len(), intact);
    assert!(intact < reference.len());
    assert!(f.skips().count("bad_crc") > 0);
    accounted(bad.len(), &got, &f);
}

#[test]
fn false_preambles_with_long_lengths_hide_no_frame() {
    // A naive framer that skips a whole bogus frame after a bad CRC loses the real frames that
    // the bogus length covers; byte-wise resync loses none.
    let clean = file("piksi_v2_20150423-154336.sbp");
    let (reference, _) = frames(&clean, 1 << 20);
    let mut bad = Vec::new();
    let mut inserted = 0u64;
    let mut last = 0usize;
    for (k, r) in reference.iter().enumerate() {
        let off = r.offset as usize;
        bad.extend_from_slice(&clean[last..off]);
        if k % 7 == 0 && off + 300 < clean.len() {
            bad.extend_from_slice(&[0x55, 0x03, 0x02, 0x01, 0x00, 0xff]);
            inserted += 1;
        }
        last = off;
    }
    bad.extend_from_slice(&clean[last..]);
    let (got, f) = frames(&bad, 333);
    assert_eq!(got.len(), reference.len());
    for (g, r) in got.iter().zip(&reference) {
        assert_eq!(g.to_bytes(), r.to_bytes());
    }
    assert_eq!(f.skips().count("bad_crc"), inserted);
    assert_eq!(f.skips().count("garbage_bytes"), inserted * 6);
    accounted(bad.len(), &got, &f);
}

#[test]
fn truncated_streams_give_the_complete_frames_and_count_the_rest() {
    let clean = file("piksi_v2_20150423-154336.sbp");
    let (reference, _) = frames(&clean, 1 << 20);
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    for _ in 0..40 {
        let cut = rng.gen_range(0..clean.len());
        let (got, f) = frames(&clean[..cut], 97);
        let want: Vec<&RawFrame> = reference
            .iter()
            .filter(|r| r.offset + r.payload.len() as u64 + 8 <= cut as u64)
            .collect();
        assert_eq!(got.len(), want.len(), "cut at {cut}");
        let at_boundary = want.last().map_or(cut == 0, |r| {
            r.offset + r.payload.len() as u64 + 8 == cut as u64
        });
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
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let mut bytes = vec![0u8; 256 * 1024];
    rng.fill(&mut bytes[..]);
    // Make preambles frequent so candidate frames are tried often.
    for i in (0..bytes.len()).step_by(50) {
        bytes[i] = 0x55;
    }
    let mut p = SbpParser::new();
    let mut n = 0usize;
    for c in bytes.chunks(4096) {
        n += p.push_and_collect(c).len();
    }
    p.finish();
    n += std::iter::from_fn(|| p.next_message()).count();
    let s = p.skips();
    assert!(s.count("bad_crc") > 1000, "{s:?}");
    assert!(s.count("garbage_bytes") as usize > bytes.len() - 300 * n.max(1));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn any_bytes_any_chunking_is_accounted(bytes in proptest::collection::vec(any::<u8>(), 0..3000),
                                           chunk in 1usize..400) {
        let (got, f) = frames(&bytes, chunk);
        accounted(bytes.len(), &got, &f);
    }

    #[test]
    fn chunking_does_not_change_the_result(chunk in 1usize..2000) {
        let clean = file("piksi_v2_20150423-154336.sbp");
        let (one, _) = frames(&clean, 1 << 20);
        let (many, f) = frames(&clean, chunk);
        prop_assert_eq!(one, many);
        prop_assert!(f.skips().is_empty());
    }
}

/// A reader that hands out at most 7 bytes a call and is interrupted every third call, like a
/// slow serial port.
struct Trickle {
    data: Vec<u8>,
    pos: usize,
    calls: usize,
}

impl std::io::Read for Trickle {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.calls += 1;
        if self.calls.is_multiple_of(3) {
            return Err(std::io::ErrorKind::Interrupted.into());
        }
        let n = buf.len().min(7).min(self.data.len() - self.pos);
        buf[..n].copy_from_slice(&self.data[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

#[test]
fn reader_over_a_trickling_stream_gives_every_frame() {
    let data = file("piksi_v2_20150423-154336.sbp");
    let (reference, _) = frames(&data, 1 << 20);
    let r = lidarnav_sbp::SbpReader::new(Trickle {
        data,
        pos: 0,
        calls: 0,
    });
    let got: Vec<u64> = r.map(|m| m.unwrap().offset).collect();
    let want: Vec<u64> = reference.iter().map(|f| f.offset).collect();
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
    let mut r = lidarnav_sbp::SbpReader::new(Broken);
    assert!(matches!(r.next(), Some(Err(e)) if e.to_string() == "unplugged"));
    assert!(r.next().is_none());
}
