//! Any bytes, split at a fuzzer-chosen point: no panic; every byte is in a frame or counted;
//! every decoded frame encodes and decodes again to the same message.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarnav_autopilot::frame::{encode, FrameReader};

fuzz_target!(|data: &[u8]| {
    let split = data.first().map_or(0, |&b| b as usize).min(data.len());
    let mut r = FrameReader::new();
    let mut frames = Vec::new();
    r.push(&data[..split]);
    while let Some(f) = r.next() {
        frames.push(f);
    }
    r.push(&data[split..]);
    while let Some(f) = r.next() {
        frames.push(f);
    }
    r.finish();
    while let Some(f) = r.next() {
        frames.push(f);
    }
    let counted =
        r.frame_bytes + r.skips.count("garbage_bytes") + r.skips.count("skipped_frame_bytes");
    assert_eq!(counted, data.len() as u64);
    for f in frames {
        let bytes = encode(f.version, f.header, &f.msg);
        let mut again = FrameReader::new();
        again.push(&bytes);
        let g = again.next().expect("an encoded frame decodes");
        assert_eq!(g.msg, f.msg);
    }
});
