#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = lidarnav_cloudio::las::read_las(std::io::Cursor::new(data.to_vec()));
});
