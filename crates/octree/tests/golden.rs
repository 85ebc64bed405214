//! Byte-for-byte agreement with liboctomap 1.9.7 (goldens in test-data/octomap/golden/,
//! each made by the command in its octo_bench.json).
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use lidarnav_octree::{InsertOptions, OcTree, OccupancyParams, ScanGraph};

struct Case {
    name: &'static str,
    graph: &'static str,
    res: f64,
    max_range: f64,
    hit: f64,
    miss: f64,
    clamp: (f64, f64),
    discretize: bool,
}

const REF: (f64, f64) = (0.12, 0.97);

fn build(c: &Case, lazy: bool, threads: usize) -> OcTree {
    let params = OccupancyParams::from_probabilities(c.hit, c.miss, c.clamp.0, c.clamp.1, 0.5);
    let mut tree = OcTree::with_params(c.res, params).unwrap();
    let opts = InsertOptions {
        max_range: c.max_range,
        lazy,
        discretize: c.discretize,
        threads,
    };
    common::insert_graph(&mut tree, c.graph, opts);
    if lazy {
        tree.update_inner_occupancy();
        tree.prune();
    }
    tree
}

/// Counts, bounding box and OctoMap's memoryUsage() against the reference's octo_bench.json.
fn check_stats(c: &Case, tree: &OcTree) {
    let j: serde_json::Value =
        serde_json::from_slice(&common::read(&format!("golden/{}/octo_bench.json", c.name)))
            .unwrap();
    let r = &j["result"];
    let st = tree.stats();
    let n = |k: &str| r[k].as_u64().unwrap() as usize;
    assert_eq!(st.nodes, n("tree_size"), "{} tree_size", c.name);
    assert_eq!(st.leaves, n("leaf_nodes"), "{} leaf_nodes", c.name);
    assert_eq!(st.inner, n("inner_nodes"), "{} inner_nodes", c.name);
    assert_eq!(st.occupied_leaves, n("occupied_leaves"), "{}", c.name);
    assert_eq!(st.free_leaves, n("free_leaves"), "{}", c.name);
    assert_eq!(tree.memory_usage_octomap(), n("memory_usage"), "{}", c.name);
    assert!(
        tree.memory_usage_nodes() < n("memory_usage"),
        "{} uses more memory",
        c.name
    );
    let (lo, hi) = tree.metric_bounds().unwrap();
    for i in 0..3 {
        let a = r["metric_min"][i].as_f64().unwrap();
        let b = r["metric_max"][i].as_f64().unwrap();
        assert!(
            (lo[i] - a).abs() < 1e-9 && (hi[i] - b).abs() < 1e-9,
            "{} bounds",
            c.name
        );
    }
}

fn check(c: &Case) {
    let mut tree = build(c, false, 1);
    check_stats(c, &tree);
    let mut ot = Vec::new();
    tree.write_ot(&mut ot).unwrap();
    let ref_ot = common::read(&format!("golden/{}/tree.ot.gz", c.name));
    common::assert_bytes_eq(&ot, &ref_ot, &format!("{} .ot", c.name));
    let mut bt = Vec::new();
    tree.write_bt(&mut bt).unwrap();
    let ref_bt = common::read(&format!("golden/{}/tree.bt.gz", c.name));
    common::assert_bytes_eq(&bt, &ref_bt, &format!("{} .bt", c.name));
}

const SPH: &str = "spherical_scan.graph.gz";
const DAT: &str = "scan_dat.graph.gz";

#[test]
fn sph_default_params_r02() {
    check(&Case {
        name: "sph__def_r0.2",
        graph: SPH,
        res: 0.2,
        max_range: -1.0,
        hit: 0.7,
        miss: 0.4,
        clamp: (0.1192, 0.971),
        discretize: false,
    });
}

#[test]
fn sph_ref_r02() {
    check(&Case {
        name: "sph__ref_r0.2",
        graph: SPH,
        res: 0.2,
        max_range: 60.0,
        hit: 0.63,
        miss: 0.4,
        clamp: REF,
        discretize: false,
    });
}

#[test]
fn sph_ref_r005() {
    check(&Case {
        name: "sph__ref_r0.05",
        graph: SPH,
        res: 0.05,
        max_range: 60.0,
        hit: 0.63,
        miss: 0.4,
        clamp: REF,
        discretize: false,
    });
}

#[test]
fn sph_ref_r01_max_range_2() {
    check(&Case {
        name: "sph__ref_r0.1_mr2",
        graph: SPH,
        res: 0.1,
        max_range: 2.0,
        hit: 0.63,
        miss: 0.4,
        clamp: REF,
        discretize: false,
    });
}

#[test]
fn dat_ref_r02() {
    check(&Case {
        name: "dat__ref_r0.2",
        graph: DAT,
        res: 0.2,
        max_range: 60.0,
        hit: 0.63,
        miss: 0.4,
        clamp: REF,
        discretize: false,
    });
}

#[test]
fn dat_ref_r02_discretize() {
    check(&Case {
        name: "dat__ref_r0.2_disc",
        graph: DAT,
        res: 0.2,
        max_range: 60.0,
        hit: 0.63,
        miss: 0.4,
        clamp: REF,
        discretize: true,
    });
}

#[test]
fn dat_ref_r01() {
    check(&Case {
        name: "dat__ref_r0.1",
        graph: DAT,
        res: 0.1,
        max_range: 60.0,
        hit: 0.63,
        miss: 0.4,
        clamp: REF,
        discretize: false,
    });
}

/// Lazy evaluation + updateInnerOccupancy + prune gives the same bytes (verified for
/// liboctomap in SEMANTICS.md §5), and so does multi-threaded ray casting.
#[test]
fn dat_r02_lazy_and_threads_match_golden() {
    let c = Case {
        name: "dat__ref_r0.2",
        graph: DAT,
        res: 0.2,
        max_range: 60.0,
        hit: 0.63,
        miss: 0.4,
        clamp: REF,
        discretize: false,
    };
    let ref_ot = common::read("golden/dat__ref_r0.2/tree.ot.gz");
    let ref_bt = common::read("golden/dat__ref_r0.2/tree.bt.gz");
    for (lazy, threads) in [(true, 1), (false, 2)] {
        let mut tree = build(&c, lazy, threads);
        let mut ot = Vec::new();
        tree.write_ot(&mut ot).unwrap();
        common::assert_bytes_eq(&ot, &ref_ot, &format!("lazy={lazy} threads={threads} .ot"));
        let mut bt = Vec::new();
        tree.write_bt(&mut bt).unwrap();
        common::assert_bytes_eq(&bt, &ref_bt, &format!("lazy={lazy} threads={threads} .bt"));
    }
}

#[test]
fn geb079_read_write_identical() {
    let raw = common::read("geb079.bt");
    let mut tree = OcTree::read_bt(&raw[..]).unwrap();
    assert_eq!(tree.size(), 532_566);
    let st = tree.stats();
    assert_eq!(st.leaves, 428_144);
    assert_eq!(st.occupied_leaves, 143_729);
    let mut ot = Vec::new();
    tree.write_ot(&mut ot).unwrap();
    common::assert_bytes_eq(
        &ot,
        &common::read("golden/read_geb079/tree.ot.gz"),
        "geb079 .ot",
    );
    // .ot round trip
    let back = OcTree::read_ot(&ot[..]).unwrap();
    let mut ot2 = Vec::new();
    back.write_ot(&mut ot2).unwrap();
    common::assert_bytes_eq(&ot2, &ot, "geb079 .ot round trip");
    let mut bt = Vec::new();
    tree.write_bt(&mut bt).unwrap();
    common::assert_bytes_eq(&bt, &raw, "geb079 .bt rewritten");
}

#[test]
fn truncated_files_are_errors_that_say_where() {
    let raw = common::read("golden/sph__ref_r0.2/tree.bt.gz");
    let data_start = raw.windows(5).position(|w| w == b"data\n").unwrap() + 5;
    for cut in (0..raw.len()).step_by(7) {
        let r = OcTree::read_bt(&raw[..cut]);
        assert!(
            r.is_err(),
            "a .bt cut at {cut} of {} was accepted",
            raw.len()
        );
        if cut > data_start {
            let msg = r.unwrap_err().to_string();
            assert!(msg.contains("byte"), "{msg}");
        }
    }
    let ot = common::read("golden/sph__ref_r0.2/tree.ot.gz");
    for cut in (0..ot.len()).step_by(13) {
        assert!(
            OcTree::read_ot(&ot[..cut]).is_err(),
            ".ot cut at {cut} accepted"
        );
    }
    let g = common::read(SPH);
    for cut in [0, 3, 4, 100, g.len() / 2, g.len() - 70, g.len() - 1] {
        assert!(
            ScanGraph::parse(&g[..cut]).is_err(),
            ".graph cut at {cut} accepted"
        );
    }
}

#[test]
fn graph_round_trip_is_byte_identical() {
    for f in [SPH, DAT] {
        let raw = common::read(f);
        let g = ScanGraph::parse(&raw).unwrap();
        let mut out = Vec::new();
        g.write(&mut out).unwrap();
        common::assert_bytes_eq(&out, &raw, f);
    }
}
