//! The parallel tree update (`--threads N`) builds the same tree as the sequential one:
//! the same `.bt`/`.ot` bytes as liboctomap's goldens, and the same bytes, counts, queries
//! and change records as `--threads 1` on real scans, on a real map updated further, and
//! on random key sets split at every depth.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use lidarnav_octree::{InsertOptions, OcTree, OcTreeKey, OccupancyParams, ScanKeys};
use proptest::prelude::*;

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

fn insert_graph(tree: &mut OcTree, graph: &str, max_range: f64, lazy: bool, threads: usize) {
    let opts = InsertOptions {
        max_range,
        lazy,
        discretize: false,
        threads,
    };
    pool(threads.max(1)).install(|| common::insert_graph(tree, graph, opts));
}

fn ot(t: &OcTree) -> Vec<u8> {
    let mut v = Vec::new();
    t.write_ot(&mut v).unwrap();
    v
}

fn bt(t: &OcTree) -> Vec<u8> {
    let mut v = Vec::new();
    t.write_bt_const(&mut v).unwrap();
    v
}

/// Everything observable of two trees: counts, file bytes, leaves, change records.
fn assert_same(a: &OcTree, b: &OcTree, what: &str) {
    assert_eq!(a.size(), b.size(), "{what}: size");
    assert_eq!(a.stats(), b.stats(), "{what}: stats");
    common::assert_bytes_eq(&ot(a), &ot(b), &format!("{what}: .ot"));
    common::assert_bytes_eq(&bt(a), &bt(b), &format!("{what}: .bt"));
    assert!(a.leaves().eq(b.leaves()), "{what}: leaves");
    assert_eq!(a.changed_keys(), b.changed_keys(), "{what}: changed keys");
    assert_eq!(a.metric_bounds(), b.metric_bounds(), "{what}: bounds");
}

/// Multi-threaded insertion against liboctomap's goldens (one scan at 0.2 and 0.1 m; the
/// spherical graph's several scans at 0.2 m, which update existing and pruned nodes).
#[test]
fn parallel_update_matches_goldens() {
    let params = OccupancyParams::from_probabilities(0.63, 0.4, 0.12, 0.97, 0.5);
    for (name, graph, res) in [
        ("dat__ref_r0.2", "scan_dat.graph.gz", 0.2),
        ("dat__ref_r0.1", "scan_dat.graph.gz", 0.1),
        ("sph__ref_r0.2", "spherical_scan.graph.gz", 0.2),
    ] {
        let ref_ot = common::read(&format!("golden/{name}/tree.ot.gz"));
        let ref_bt = common::read(&format!("golden/{name}/tree.bt.gz"));
        for threads in [2, 4] {
            let mut t = OcTree::with_params(res, params).unwrap();
            insert_graph(&mut t, graph, 60.0, false, threads);
            common::assert_bytes_eq(&ot(&t), &ref_ot, &format!("{name} threads={threads} .ot"));
            let mut bytes = Vec::new();
            t.write_bt(&mut bytes).unwrap();
            common::assert_bytes_eq(&bytes, &ref_bt, &format!("{name} threads={threads} .bt"));
        }
    }
}

/// A real map (geb079.bt, pruned, with change tracking on) updated by a real scan, and the
/// spherical graph inserted lazily: threads 2 and 4 equal threads 1 in everything.
#[test]
fn parallel_update_equals_sequential_on_real_maps() {
    let base = OcTree::read_bt(&common::read("geb079.bt")[..]).unwrap();
    let mut seq = base.clone();
    seq.enable_change_detection(true);
    insert_graph(&mut seq, "scan_dat.graph.gz", 30.0, false, 1);
    assert!(seq.num_changes() > 0);
    for threads in [2, 4] {
        let mut par = base.clone();
        par.enable_change_detection(true);
        insert_graph(&mut par, "scan_dat.graph.gz", 30.0, false, threads);
        assert_same(&seq, &par, &format!("geb079 + scan_dat, threads={threads}"));
        // queries at the scan's voxels and around them
        for l in seq.leaves().step_by(97) {
            for dk in [0u16, 1, 3] {
                let k = OcTreeKey([
                    l.min_key.0[0].wrapping_add(dk),
                    l.min_key.0[1],
                    l.min_key.0[2],
                ]);
                assert_eq!(seq.search(k), par.search(k), "search {k:?}");
            }
        }
    }
    let params = OccupancyParams::from_probabilities(0.7, 0.4, 0.1192, 0.971, 0.5);
    let mut seq = OcTree::with_params(0.1, params).unwrap();
    insert_graph(&mut seq, "spherical_scan.graph.gz", -1.0, true, 1);
    for threads in [2, 4] {
        let mut par = OcTree::with_params(0.1, params).unwrap();
        insert_graph(&mut par, "spherical_scan.graph.gz", -1.0, true, threads);
        assert_same(&seq, &par, &format!("spherical lazy, threads={threads}"));
    }
}

/// The parallel insertion from page sets forced into its corner cases on a real map with
/// change tracking (geb079.bt + scan_dat, 30 m range) and on an empty one at 0.05 m (half of
/// the cases, by counts and `.ot` bytes): every
/// split depth from whole pages to 64-word runs (targets 1 … 2²⁰), ray casting in many
/// small chunks (several page sets per page to merge), reserves of 0 and 50 blocks (the
/// workers stop and are finished sequentially); each equals the sequential insertion.
#[test]
fn parallel_insertion_from_pages_equals_sequential() {
    let g = lidarnav_octree::ScanGraph::parse(&common::read("scan_dat.graph.gz")).unwrap();
    let (pts, origin) = g.nodes[0].to_world();
    let base = OcTree::read_bt(&common::read("geb079.bt")[..]).unwrap();
    let opts = InsertOptions {
        max_range: 30.0,
        lazy: false,
        discretize: false,
        threads: 2,
    };
    let mut seq = base.clone();
    seq.enable_change_detection(true);
    let want = seq.insert_point_cloud_with(&pts, origin, InsertOptions { threads: 1, ..opts });
    let params = OccupancyParams::from_probabilities(0.63, 0.4, 0.12, 0.97, 0.5);
    let mut fine = OcTree::with_params(0.05, params).unwrap();
    let fine_opts = InsertOptions {
        max_range: 60.0,
        ..opts
    };
    fine.insert_point_cloud_with(
        &pts,
        origin,
        InsertOptions {
            threads: 1,
            ..fine_opts
        },
    );
    for (i, (threads, chunk, target, reserve)) in [
        (2, 2048, None, None),
        (2, 500, Some(1), None),
        (4, 300, Some(8), Some(0)),
        (2, 4096, Some(64), Some(50)),
        (3, 1000, Some(1000), None),
        (2, 2048, Some(1 << 20), Some(0)),
    ]
    .into_iter()
    .enumerate()
    {
        let what =
            format!("threads {threads}, chunk {chunk}, target {target:?}, reserve {reserve:?}");
        let mut par = base.clone();
        par.enable_change_detection(true);
        let got = pool(threads).install(|| {
            par.insert_point_cloud_parallel(&pts, origin, opts, chunk, target, reserve)
        });
        assert_eq!(got, want, "{what}: stats");
        assert_same(&seq, &par, &format!("geb079 + scan_dat, {what}"));
        if i % 2 == 1 {
            // (half of the cases at 0.05 m, to keep the test quick)
            continue;
        }
        let mut f = OcTree::with_params(0.05, params).unwrap();
        pool(threads).install(|| {
            f.insert_point_cloud_parallel(&pts, origin, fine_opts, chunk, target, reserve)
        });
        assert_eq!(fine.size(), f.size(), "scan_dat at 0.05 m, {what}: size");
        assert_eq!(fine.stats(), f.stats(), "scan_dat at 0.05 m, {what}: stats");
        common::assert_bytes_eq(&ot(&fine), &ot(&f), &format!("scan_dat at 0.05 m, {what}"));
    }
}

fn scan_keys(keys: &[([u16; 3], bool)], skip: usize) -> ScanKeys {
    let mut free = std::collections::BTreeSet::new();
    let mut occ = std::collections::BTreeSet::new();
    for (i, (k, hit)) in keys.iter().enumerate() {
        if (i + skip).is_multiple_of(3) {
            continue;
        }
        // some keys alternate between hit and miss from scan to scan, so that occupancy
        // flips back and change records get removed again
        if *hit ^ (i.is_multiple_of(5) && !skip.is_multiple_of(2)) {
            occ.insert(OcTreeKey(*k).morton());
        } else {
            free.insert(OcTreeKey(*k).morton());
        }
    }
    for k in &occ {
        free.remove(k);
    }
    ScanKeys {
        free: free.into_iter().collect(),
        occupied: occ.into_iter().collect(),
        rays_out_of_bounds: 0,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Random scans in a small cube around the centre (so that nodes clamp, prune and get
    /// expanded again) and a few far keys (other root octants), several scans on one tree,
    /// split at depths 0 to 12: the parallel update equals the sequential one.
    #[test]
    fn parallel_update_equals_sequential_on_random_keys(
        near in prop::collection::vec((prop::array::uniform3(32760u16..32776), any::<bool>()), 1..300),
        far in prop::collection::vec((prop::array::uniform3(any::<u16>()), any::<bool>()), 0..20),
        scans in 1usize..5,
        lazy in any::<bool>(),
        target in prop::sample::select(vec![1usize, 2, 8, 64, 4096, 1 << 20]),
        threads in prop::sample::select(vec![2usize, 4]),
        reserve in prop::sample::select(vec![None, Some(0usize), Some(20), Some(300)]),
    ) {
        let params = OccupancyParams::from_probabilities(0.7, 0.4, 0.3, 0.8, 0.5);
        let mut a = OcTree::with_params(0.1, params).unwrap();
        let mut b = OcTree::with_params(0.1, params).unwrap();
        a.enable_change_detection(true);
        b.enable_change_detection(true);
        let keys: Vec<_> = near.iter().chain(&far).copied().collect();
        let p = pool(threads);
        for s in 0..scans {
            let sk = scan_keys(&keys, s);
            a.apply_scan_keys(&sk, lazy);
            p.install(|| b.apply_scan_keys_parallel(&sk, lazy, target, reserve));
            prop_assert_eq!(a.size(), b.size());
            prop_assert_eq!(a.changed_keys(), b.changed_keys());
            if s == 1 {
                a.reset_change_detection();
                b.reset_change_detection();
            }
        }
        prop_assert_eq!(a.stats(), b.stats());
        prop_assert!(ot(&a) == ot(&b), ".ot differs");
        prop_assert!(bt(&a) == bt(&b), ".bt differs");
        for (k, _) in &keys {
            let k = OcTreeKey(*k);
            prop_assert_eq!(a.search(k), b.search(k));
        }
        // the pool stays consistent for later sequential updates
        let sk = scan_keys(&keys, 7);
        a.apply_scan_keys(&sk, false);
        b.apply_scan_keys(&sk, false);
        prop_assert!(ot(&a) == ot(&b), ".ot differs after a sequential scan");
    }
}

/// A 32³ cube of free voxels, pruned to one leaf at depth 11 (above the deepest split
/// depth 12), then scans that stop at it (early exit for every key), expand it again
/// (hits) or mix both, with change tracking on.
#[test]
fn pruned_leaves_above_the_split_depth() {
    let params = OccupancyParams::from_probabilities(0.7, 0.4, 0.3, 0.8, 0.5);
    let cube = |lo: u16, n: u16, step: u16| -> Vec<u64> {
        let mut v = Vec::new();
        for x in (lo..lo + n).step_by(step as usize) {
            for y in (lo..lo + n).step_by(step as usize) {
                for z in (lo..lo + n).step_by(step as usize) {
                    v.push(OcTreeKey([x, y, z]).morton());
                }
            }
        }
        v.sort_unstable();
        v
    };
    let full = cube(32736, 32, 1);
    let sparse = cube(32737, 30, 7);
    let far = cube(40000, 4, 1);
    let scans: Vec<(Vec<u64>, Vec<u64>)> = vec![
        (full.clone(), far.clone()),
        (full.clone(), far.clone()),
        (full.clone(), vec![]),
        (sparse.clone(), far.clone()), // every key of the cube stops at the pruned leaf
        (vec![], sparse.clone()),      // hits: the leaf is expanded
        (full.clone(), vec![]),
        (full.clone(), vec![]),
        (far.clone(), sparse.clone()),
    ];
    for (target, threads, reserve) in [
        (1usize << 20, 2usize, None),
        (64, 4, None),
        (8, 2, None),
        (64, 2, Some(0)),
        (1 << 20, 4, Some(500)),
    ] {
        let mut a = OcTree::with_params(0.1, params).unwrap();
        let mut b = OcTree::with_params(0.1, params).unwrap();
        let p = pool(threads);
        for (i, (free, occupied)) in scans.iter().enumerate() {
            if i == 2 {
                a.enable_change_detection(true);
                b.enable_change_detection(true);
            }
            let free: Vec<u64> = free
                .iter()
                .copied()
                .filter(|m| occupied.binary_search(m).is_err())
                .collect();
            let sk = ScanKeys {
                free,
                occupied: occupied.clone(),
                rays_out_of_bounds: 0,
            };
            a.apply_scan_keys(&sk, false);
            p.install(|| b.apply_scan_keys_parallel(&sk, false, target, reserve));
            assert_same(
                &a,
                &b,
                &format!("scan {i}, target {target}, reserve {reserve:?}"),
            );
        }
        // the cube really was pruned above depth 12 at some point
        assert!(a.size() < 4000, "{}", a.size());
    }
}

/// An empty scan leaves the tree as it is, empty or not (found by the `scan_keys` fuzz
/// target: the split used to create the root).
#[test]
fn empty_scan_changes_nothing() {
    let p = pool(2);
    let empty = ScanKeys::default();
    let mut t = OcTree::new(0.1).unwrap();
    for target in [1, 8, 1 << 20] {
        p.install(|| t.apply_scan_keys_parallel(&empty, false, target, None));
        assert_eq!(t.size(), 0);
        assert!(t.root_info().is_none());
    }
}

/// Groups that stop at a pruned leaf above the split depth (every key at the clamp) are
/// skipped; their page bits must still be cleared, or the pooled page sets would hand
/// stale keys to the next scan. A 32³ cube pruned to one leaf at depth 11, then scans
/// from inside it whose rays (truncated at 1 m, so no occupied ends) stay in it, split at
/// depth 12, then ordinary scans elsewhere: all equal the sequential insertion.
#[test]
fn skipped_groups_leave_the_page_sets_clean() {
    let params = OccupancyParams::from_probabilities(0.7, 0.4, 0.3, 0.8, 0.5);
    let mut cube = Vec::new();
    for x in 32768..32800u16 {
        for y in 32768..32800u16 {
            for z in 32768..32800u16 {
                cube.push(OcTreeKey([x, y, z]).morton());
            }
        }
    }
    cube.sort_unstable();
    let free = ScanKeys {
        free: cube,
        occupied: vec![],
        rays_out_of_bounds: 0,
    };
    let mut a = OcTree::with_params(0.1, params).unwrap();
    for _ in 0..6 {
        a.apply_scan_keys(&free, false);
    }
    assert_eq!(a.size(), 12, "the cube is one pruned leaf at depth 11");
    let mut b = a.clone();
    // rays from the cube's centre, 5 m long, truncated at 1 m
    let sphere = |c: [f32; 3], r: f32, n: usize| -> Vec<[f32; 3]> {
        (0..n)
            .map(|i| {
                let t = i as f32 * 2.399_963;
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let s = (1.0 - z * z).sqrt();
                [c[0] + r * s * t.cos(), c[1] + r * s * t.sin(), c[2] + r * z]
            })
            .collect()
    };
    let p = pool(2);
    let inside = [1.55f32, 1.57, 1.53];
    let far = [9.0f32, -4.0, 1.0];
    for (i, (origin, points, max_range)) in [
        (inside, sphere(inside, 5.0, 3000), 1.0),
        (far, sphere(far, 3.0, 2000), 60.0),
        (inside, sphere(inside, 5.0, 500), 1.0),
        (far, sphere(far, 7.0, 2000), 60.0),
    ]
    .into_iter()
    .enumerate()
    {
        let opts = InsertOptions {
            max_range,
            lazy: false,
            discretize: false,
            threads: 2,
        };
        let want = a.insert_point_cloud_with(&points, origin, InsertOptions { threads: 1, ..opts });
        let got = p.install(|| {
            b.insert_point_cloud_parallel(&points, origin, opts, 64, Some(1 << 20), None)
        });
        assert_eq!(got, want, "scan {i}: stats");
        assert_same(&a, &b, &format!("scan {i}"));
    }
    // the rays from inside changed nothing: they all stopped at the pruned cube
    assert!(a.search(OcTreeKey([32770, 32770, 32770])).is_some());
}
