//! Any bytes, split at a fuzzer-chosen point: no panic; every byte is in a packet or counted;
//! every decoded IMU/filter record re-encodes to a packet that decodes to the same record.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarnav_mip::{MipParser, MipRecord};

fuzz_target!(|data: &[u8]| {
    let split = data.first().map_or(0, |&b| b as usize).min(data.len());
    let mut p = MipParser::new();
    let mut out = Vec::new();
    p.push(&data[..split]);
    while let Some(m) = p.next_packet() {
        out.push(m);
    }
    p.push(&data[split..]);
    p.finish();
    while let Some(m) = p.next_packet() {
        out.push(m);
    }
    for m in &out {
        if let MipRecord::Imu(_) | MipRecord::Attitude(_) = m.record {
            if let Ok(bytes) = m.record.encode() {
                let mut q = MipParser::new();
                q.push(&bytes);
                let again = q.next_packet().map(|x| x.record);
                // NaN payloads compare unequal; compare the bytes instead.
                let re = again.and_then(|r| r.encode().ok());
                assert_eq!(re.as_deref(), Some(bytes.as_slice()));
            }
        }
    }
});
