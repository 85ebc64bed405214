#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = lidarnav_cloudio::pcd::read_pcd(data, &Default::default());
});
