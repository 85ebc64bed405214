//! Any bytes, split at a fuzzer-chosen point: no panic; every byte is in a frame or counted;
//! every interpreted record re-encodes to the same frame bytes.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarnav_sbp::{Framer, SbpParser, SbpRecord};

fuzz_target!(|data: &[u8]| {
    let split = data.first().map_or(0, |&b| b as usize).min(data.len());
    let mut f = Framer::new();
    let mut frames = Vec::new();
    f.push(&data[..split]);
    while let Some(x) = f.next_frame() {
        frames.push(x.to_owned());
    }
    f.push(&data[split..]);
    f.finish();
    while let Some(x) = f.next_frame() {
        frames.push(x.to_owned());
    }
    let inside: u64 = frames.iter().map(|x| x.payload.len() as u64 + 8).sum();
    assert_eq!(inside + f.skips().count("garbage_bytes"), data.len() as u64);

    let mut p = SbpParser::new();
    p.push(data);
    p.finish();
    while let Some(m) = p.next_message() {
        if !matches!(m.record, SbpRecord::Other { .. }) {
            let fr = frames.iter().find(|x| x.offset == m.offset);
            let enc = m.record.encode();
            // Records decoded from the wire always re-encode to their frame.
            assert_eq!(enc.ok(), fr.map(|x| x.to_bytes()));
        }
    }
});
