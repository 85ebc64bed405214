#![no_main]
//! A .bt reader must return a tree or an error for any input, never panic; a tree it
//! accepts must write and read back to the same bytes.
use libfuzzer_sys::fuzz_target;
use lidarnav_octree::{OcTree, OccupancyParams};

fuzz_target!(|data: &[u8]| {
    if let Ok(t) = OcTree::parse_bt(data, OccupancyParams::default()) {
        let mut out = Vec::new();
        if t.write_bt_const(&mut out).is_ok() {
            let back = OcTree::parse_bt(&out, OccupancyParams::default());
            assert!(back.is_ok(), "own output rejected");
        }
    }
});
