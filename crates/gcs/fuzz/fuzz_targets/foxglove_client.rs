//! Any bytes as a Foxglove client's text frame and as a Message Data frame: an error or a
//! value, never a panic; a parsed Message Data frame re-encodes to the same bytes.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarnav_gcs::foxglove_wire::{message_data, parse_client, parse_message_data};

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = parse_client(text);
    }
    if let Some((id, t, payload)) = parse_message_data(data) {
        assert_eq!(message_data(id, t, payload), data);
    }
});
