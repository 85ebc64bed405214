#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(mut r) = lidarnav_record::McapReader::new(data) {
        while let Some(m) = r.next_message() {
            if m.is_err() {
                break;
            }
        }
        let _ = r.report();
    }
});
