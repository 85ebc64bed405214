//! Helpers shared by the integration tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]
use lidarnav_octree::{InsertOptions, OcTree, ScanGraph};
use std::io::Read;

/// Inserts every scan of the test-data graph `graph` into `tree` with these options.
pub fn insert_graph(tree: &mut OcTree, graph: &str, opts: InsertOptions) {
    let g = ScanGraph::parse(&read(graph)).unwrap();
    for node in &g.nodes {
        let (pts, origin) = node.to_world();
        tree.insert_point_cloud_with(&pts, origin, opts);
    }
}

pub fn data(rel: &str) -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/octomap/").to_string() + rel
}

pub fn read(rel: &str) -> Vec<u8> {
    let p = data(rel);
    let raw = std::fs::read(&p).unwrap_or_else(|e| panic!("{p}: {e}"));
    if p.ends_with(".gz") {
        let mut out = Vec::new();
        flate2::read::GzDecoder::new(&raw[..])
            .read_to_end(&mut out)
            .unwrap();
        out
    } else {
        raw
    }
}

/// Index of the first differing byte, for readable failures.
pub fn first_diff(a: &[u8], b: &[u8]) -> Option<usize> {
    a.iter()
        .zip(b)
        .position(|(x, y)| x != y)
        .or(if a.len() == b.len() {
            None
        } else {
            Some(a.len().min(b.len()))
        })
}

pub fn assert_bytes_eq(ours: &[u8], theirs: &[u8], what: &str) {
    if let Some(i) = first_diff(ours, theirs) {
        panic!(
            "{what}: differs at byte {i} (ours {} bytes, reference {} bytes)",
            ours.len(),
            theirs.len()
        );
    }
}
