//! Any bytes as a servo packet and as a JSON state datagram: no panic; what decodes
//! encodes again to what decodes the same.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarnav_sitl::{PhysicsState, ServoPacket};

fuzz_target!(|data: &[u8]| {
    if let Ok(p) = ServoPacket::decode(data) {
        assert_eq!(p.encode(), data);
    }
    if let Ok(s) = PhysicsState::parse_datagram(data) {
        let d = s.to_datagram().expect("a parsed state has finite numbers");
        assert_eq!(PhysicsState::parse_datagram(&d).ok(), Some(s));
    }
});
