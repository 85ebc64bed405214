//! Any bytes, split at a fuzzer-chosen point: no panic; every byte is in a frame or counted;
//! every decoded frame encodes (as MAVLink 2, which carries every field: a MAVLink 1 frame
//! may bring extension bytes that MAVLink 1 encoding leaves out) and decodes again to the
//! same message (the same bytes again).
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarnav_autopilot::frame::{encode, FrameReader};
use lidarnav_autopilot::mavlink::MavlinkVersion;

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
        let bytes = encode(MavlinkVersion::V2, f.header, &f.msg);
        let mut again = FrameReader::new();
        again.push(&bytes);
        let g = again.next().expect("an encoded frame decodes");
        // compared as bytes: a NaN field is not equal to itself
        assert_eq!(encode(MavlinkVersion::V2, g.header, &g.msg), bytes);
    }
});
