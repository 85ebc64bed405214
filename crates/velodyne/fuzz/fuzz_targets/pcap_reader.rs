#![no_main]
//! Any file: the pcap/pcapng reader never panics and ends (error or end of file).
use libfuzzer_sys::fuzz_target;
use lidarnav_velodyne::*;

fuzz_target!(|data: &[u8]| {
    if let Ok(r) = PcapReader::new(data) {
        let mut r = r.velodyne_only();
        let mut dec = Decoder::new(DecoderConfig::default());
        let mut out = Vec::new();
        for d in (&mut r).take(100_000) {
            match d {
                Ok(d) => {
                    let _ = dec.decode(&d.payload, 0.0, &mut out);
                }
                Err(_) => break,
            }
        }
        let _ = r.skip_stats().total();
    }
});
