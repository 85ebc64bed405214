#![no_main]
//! The ScanGraph reader must return a graph or an error for any input, never panic.
use libfuzzer_sys::fuzz_target;
use lidarnav_octree::ScanGraph;

fuzz_target!(|data: &[u8]| {
    if let Ok(g) = ScanGraph::parse(data) {
        let mut out = Vec::new();
        assert!(g.write(&mut out).is_ok());
    }
});
