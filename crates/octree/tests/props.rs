//! Property tests: ray keys against a brute-force voxel walk, pruning and expansion never
//! change a query, the Morton-ordered batch update equals OctoMap's key-by-key updateNode,
//! .bt/.ot round trips, no input makes a reader panic, and the scan insertion equals
//! OctoMap's computeUpdate + updateNode spelled out key by key.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_octree::{
    ray_keys, InsertOptions, KeyMap, OcTree, OcTreeKey, OccupancyParams, ScanKeys,
};
use proptest::prelude::*;

/// Brute force: every voxel (in the keys' bounding box) the segment passes through with a
/// positive length, by exact slab clipping in f64. Returns None if the segment comes within
/// `eps` of a voxel boundary crossing ambiguity (edges/corners), where the DDA's tie rule
/// decides.
fn brute_force(res: f64, o: [f32; 3], e: [f32; 3]) -> Option<Vec<OcTreeKey>> {
    let km = KeyMap::new(res);
    let ko = km.point_to_key(o)?;
    let ke = km.point_to_key(e)?;
    let o64 = o.map(f64::from);
    let e64 = e.map(f64::from);
    let d = [e64[0] - o64[0], e64[1] - o64[1], e64[2] - o64[2]];
    let lo = [0, 1, 2].map(|i| ko.0[i].min(ke.0[i]));
    let hi = [0, 1, 2].map(|i| ko.0[i].max(ke.0[i]));
    let mut out = Vec::new();
    let eps = 1e-6;
    for x in lo[0]..=hi[0] {
        for y in lo[1]..=hi[1] {
            for z in lo[2]..=hi[2] {
                let k = [x, y, z];
                let (mut t0, mut t1) = (0.0f64, 1.0f64);
                for i in 0..3 {
                    let bmin = (f64::from(k[i]) - 32768.0) * res;
                    let bmax = bmin + res;
                    if d[i] == 0.0 {
                        if o64[i] < bmin || o64[i] >= bmax {
                            t1 = -1.0;
                        }
                    } else {
                        let a = (bmin - o64[i]) / d[i];
                        let b = (bmax - o64[i]) / d[i];
                        t0 = t0.max(a.min(b));
                        t1 = t1.min(a.max(b));
                    }
                }
                let len = t1 - t0;
                if len.abs() < eps {
                    return None; // grazes an edge or corner: ambiguous
                }
                if len > 0.0 {
                    out.push(OcTreeKey(k));
                }
            }
        }
    }
    Some(out)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn ray_keys_match_brute_force(
        res in prop::sample::select(vec![0.05f64, 0.1, 0.2, 0.37]),
        o in prop::array::uniform3(-3.0f32..3.0),
        e in prop::array::uniform3(-3.0f32..3.0),
    ) {
        let km = KeyMap::new(res);
        let ko = km.point_to_key(o).unwrap();
        let ke = km.point_to_key(e).unwrap();
        let mut ray = Vec::new();
        prop_assert!(ray_keys(&km, o, e, &mut ray));
        if ko == ke {
            prop_assert!(ray.is_empty());
            return Ok(());
        }
        let Some(mut expect) = brute_force(res, o, e) else { return Ok(()) };
        // the end voxel is excluded; skip cases where the end lies within float noise of
        // a voxel face (the DDA's float length decides there)
        let near_face = (0..3).any(|i| {
            let s = f64::from(e[i]) / res;
            (s - s.round()).abs() < 1e-4
        });
        prop_assume!(!near_face);
        expect.retain(|k| *k != ke);
        // the walk: starts at the origin voxel, 6-connected steps, no repeats
        prop_assert_eq!(ray[0], ko);
        for w in ray.windows(2) {
            let diff: i32 = (0..3).map(|i| (i32::from(w[0].0[i]) - i32::from(w[1].0[i])).abs()).sum();
            prop_assert_eq!(diff, 1);
        }
        let mut got = ray.clone();
        got.sort();
        expect.sort();
        prop_assert_eq!(got, expect);
    }

    #[test]
    fn batch_update_equals_key_by_key_update(
        keys in prop::collection::vec((prop::array::uniform3(32760u16..32776), any::<bool>()), 1..300),
        scans in 1usize..4,
        lazy in any::<bool>(),
    ) {
        let params = OccupancyParams::from_probabilities(0.7, 0.4, 0.3, 0.8, 0.5);
        let mut a = OcTree::with_params(0.1, params).unwrap();
        let mut b = OcTree::with_params(0.1, params).unwrap();
        for s in 0..scans {
            // one "scan": distinct free and occupied keys
            let mut free = std::collections::BTreeSet::new();
            let mut occ = std::collections::BTreeSet::new();
            for (i, (k, hit)) in keys.iter().enumerate() {
                if (i + s) % 3 == 0 { continue; }
                let k = OcTreeKey(*k);
                if *hit { occ.insert(k); } else { free.insert(k); }
            }
            for k in &occ { free.remove(k); }
            for k in &free { a.update_node_hit(*k, false, lazy); }
            for k in &occ { a.update_node_hit(*k, true, lazy); }
            let mut sk = ScanKeys {
                free: free.iter().map(|k| k.morton()).collect(),
                occupied: occ.iter().map(|k| k.morton()).collect(),
                rays_out_of_bounds: 0,
            };
            sk.free.sort_unstable();
            sk.occupied.sort_unstable();
            b.apply_scan_keys(&sk, lazy);
        }
        let (mut oa, mut ob) = (Vec::new(), Vec::new());
        a.write_ot(&mut oa).unwrap();
        b.write_ot(&mut ob).unwrap();
        prop_assert_eq!(a.size(), b.size());
        prop_assert!(oa == ob, "trees differ");
    }

    #[test]
    fn pruning_and_expansion_never_change_queries(
        keys in prop::collection::vec((prop::array::uniform3(32764u16..32772), -2.0f32..2.0), 1..400),
        probes in prop::collection::vec(prop::array::uniform3(32760u16..32776), 50),
    ) {
        let params = OccupancyParams::default();
        let mut t = OcTree::with_params(0.1, params).unwrap();
        for (k, v) in &keys {
            // coarse values make collapsible octants likely
            let v = (v * 2.0).round() / 2.0;
            t.set_node_value(OcTreeKey(*k), v, true);
        }
        t.update_inner_occupancy();
        let q = |t: &OcTree| -> Vec<Option<(u32, bool)>> {
            probes.iter().map(|p| t.search(OcTreeKey(*p)).map(|n| (n.log_odds.to_bits(), t.is_occupied(&n)))).collect()
        };
        let before = q(&t);
        let mut pruned = t.clone();
        pruned.prune();
        prop_assert!(pruned.size() <= t.size());
        prop_assert_eq!(&q(&pruned), &before);
        let mut expanded = pruned.clone();
        expanded.expand();
        prop_assert_eq!(&q(&expanded), &before);
        // casting a ray gives the same answer too
        let o = [0.05f32, 0.05, 0.05];
        for d in [[1.0f32, 0.2, 0.1], [-0.3, 1.0, -0.2], [0.1, -0.4, 1.0]] {
            prop_assert_eq!(t.cast_ray(o, d, true, 2.0), pruned.cast_ray(o, d, true, 2.0));
            prop_assert_eq!(t.cast_ray(o, d, false, -1.0), pruned.cast_ray(o, d, false, -1.0));
        }
    }

    #[test]
    fn bt_and_ot_round_trip(
        keys in prop::collection::vec((prop::array::uniform3(32700u16..32840), any::<bool>()), 1..300),
    ) {
        let mut t = OcTree::with_params(0.2, OccupancyParams::default()).unwrap();
        for (k, hit) in &keys {
            t.update_node_hit(OcTreeKey(*k), *hit, false);
        }
        // .ot: exact
        let mut ot = Vec::new();
        t.write_ot(&mut ot).unwrap();
        let back = OcTree::read_ot(&ot[..]).unwrap();
        let mut ot2 = Vec::new();
        back.write_ot(&mut ot2).unwrap();
        prop_assert!(ot == ot2);
        // .bt: the maximum-likelihood tree survives exactly
        let mut bt = Vec::new();
        let mut ml = t.clone();
        ml.write_bt(&mut bt).unwrap();
        let read = OcTree::read_bt(&bt[..]).unwrap();
        prop_assert_eq!(read.size(), ml.size());
        for (k, _) in &keys {
            let key = OcTreeKey(*k);
            prop_assert_eq!(read.is_occupied_key(key), t.is_occupied_key(key));
        }
        let mut bt2 = Vec::new();
        read.write_bt_const(&mut bt2).unwrap();
        prop_assert!(bt == bt2);
    }

    #[test]
    fn readers_never_panic_on_garbage(data in prop::collection::vec(any::<u8>(), 0..400), cut in 0usize..400) {
        let mut bt = b"# Octomap OcTree binary file\nid OcTree\nsize 9\nres 0.1\ndata\n".to_vec();
        bt.extend_from_slice(&data);
        let _ = OcTree::parse_bt(&bt, OccupancyParams::default());
        let mut ot = b"# Octomap OcTree file\nid OcTree\nsize 9\nres 0.1\ndata\n".to_vec();
        ot.extend_from_slice(&data);
        let _ = OcTree::parse_ot(&ot, OccupancyParams::default());
        let _ = lidarnav_octree::ScanGraph::parse(&data);
        let _ = OcTree::parse_bt(&data[..cut.min(data.len())], OccupancyParams::default());
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 60, ..ProptestConfig::default() })]

    /// Change tracking reports exactly the voxels that were created or whose occupancy
    /// state flipped, as seen by comparing queries before and after (what the planner relies
    /// on to revalidate a plan).
    #[test]
    fn change_tracking_matches_query_differences(
        first in prop::collection::vec(prop::array::uniform3(-1.0f32..1.0), 1..40),
        second in prop::collection::vec(prop::array::uniform3(-1.0f32..1.0), 1..40),
    ) {
        let params = OccupancyParams::from_probabilities(0.7, 0.4, 0.12, 0.97, 0.5);
        let mut t = OcTree::with_params(0.1, params).unwrap();
        let o = [0.01f32, 0.02, 0.03];
        t.insert_point_cloud(&first, o, -1.0, false, false);
        let before = t.clone();
        t.enable_change_detection(true);
        t.insert_point_cloud(&second, o, -1.0, false, false);
        t.insert_point_cloud(&first, o, -1.0, false, false);
        let changed: std::collections::BTreeMap<OcTreeKey, bool> = t.changed_keys().into_iter().collect();
        for x in 32757u16..32780 {
            for y in 32757u16..32780 {
                for z in 32757u16..32780 {
                    let k = OcTreeKey::new(x, y, z);
                    let (a, b) = (before.is_occupied_key(k), t.is_occupied_key(k));
                    match (a, b) {
                        (None, Some(_)) => prop_assert_eq!(changed.get(&k), Some(&true), "{:?}", k),
                        (Some(p), Some(q)) if p != q => prop_assert_eq!(changed.get(&k), Some(&false), "{:?}", k),
                        _ => prop_assert!(!changed.contains_key(&k), "{:?} reported but unchanged", k),
                    }
                }
            }
        }
    }
}

/// OctoMap's `computeUpdate` for one scan, written out from SEMANTICS.md §4 with the
/// single-ray `ray_keys` (itself checked against the brute force above): the free and the
/// occupied keys, occupied removed from free.
fn reference_update(
    res: f64,
    points: &[[f32; 3]],
    origin: [f32; 3],
    max_range: f64,
) -> (
    std::collections::BTreeSet<OcTreeKey>,
    std::collections::BTreeSet<OcTreeKey>,
) {
    let km = KeyMap::new(res);
    let (mut free, mut occ) = (
        std::collections::BTreeSet::new(),
        std::collections::BTreeSet::new(),
    );
    let mut ray = Vec::new();
    for &p in points {
        let d = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
        let norm = f64::from(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let end = if max_range < 0.0 || norm <= max_range {
            if let Some(k) = km.point_to_key(p) {
                occ.insert(k);
            }
            p
        } else {
            let n = norm as f32;
            let r = max_range as f32;
            [0, 1, 2].map(|i| origin[i] + d[i] / n * r)
        };
        if ray_keys(&km, origin, end, &mut ray) {
            free.extend(ray.iter().copied());
        }
    }
    for k in &occ {
        free.remove(k);
    }
    (free, occ)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

    /// The scan insertion (multi-ray SIMD walk into paged bitmaps, batched ray starts, the
    /// fused read-out of the sequential path, the list path of `compute_update` +
    /// `apply_scan_keys`) equals OctoMap's semantics spelled out key by key: the same free
    /// and occupied sets as `reference_update`, and the same tree as `updateNode` per key
    /// (free first, then occupied), over two scans from different origins. The clouds are
    /// wide enough at 0.05 m for rays to cross many 64³-voxel pages, with lattice points
    /// (ties, axis-aligned rays) and points beyond the max range.
    #[test]
    fn scan_insertion_equals_key_by_key_reference(
        res in prop::sample::select(vec![0.05f64, 0.1, 0.2]),
        scans in prop::collection::vec(
            (
                prop::array::uniform3(-2.0f32..2.0),
                prop::collection::vec(
                    prop_oneof![
                        prop::array::uniform3(-12.0f32..12.0),
                        prop::array::uniform3((-40i32..40).prop_map(|i| i as f32 * 0.1)),
                    ],
                    1..120,
                ),
            ),
            1..3,
        ),
        max_range in prop::sample::select(vec![-1.0f64, 6.0, 30.0]),
        lazy in any::<bool>(),
        chunk in prop::sample::select(vec![1usize, 7, 64]),
        target in prop::sample::select(vec![None, Some(1usize), Some(8), Some(64), Some(1 << 20)]),
        reserve in prop::sample::select(vec![None, Some(0usize), Some(30)]),
    ) {
        let params = OccupancyParams::from_probabilities(0.7, 0.4, 0.12, 0.97, 0.5);
        let mut want = OcTree::with_params(res, params).unwrap();
        let mut fused = OcTree::with_params(res, params).unwrap();
        let mut lists = OcTree::with_params(res, params).unwrap();
        // the parallel insertion from page sets, forced on whatever the size, with rays
        // cast in chunks of `chunk` points (several page sets to merge) and the update
        // split into `target` subtrees (whole pages, or runs of a page's words)
        let mut par = OcTree::with_params(res, params).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let par_opts = InsertOptions { max_range, lazy, discretize: false, threads: 2 };
        for (origin, points) in &scans {
            let (free, occ) = reference_update(res, points, *origin, max_range);
            for k in &free {
                want.update_node_hit(*k, false, lazy);
            }
            for k in &occ {
                want.update_node_hit(*k, true, lazy);
            }
            let st = fused.insert_point_cloud(points, *origin, max_range, lazy, false);
            prop_assert_eq!((st.free, st.occupied), (free.len(), occ.len()));
            let st = pool.install(|| {
                par.insert_point_cloud_parallel(points, *origin, par_opts, chunk, target, reserve)
            });
            prop_assert_eq!((st.free, st.occupied), (free.len(), occ.len()));
            let keys = lists.compute_update(points, *origin, max_range, false, 1);
            let morton = |s: &std::collections::BTreeSet<OcTreeKey>| {
                let mut v: Vec<u64> = s.iter().map(|k| k.morton()).collect();
                v.sort_unstable();
                v
            };
            prop_assert_eq!(&keys.free, &morton(&free));
            prop_assert_eq!(&keys.occupied, &morton(&occ));
            lists.apply_scan_keys(&keys, lazy);
        }
        if lazy {
            for t in [&mut want, &mut fused, &mut lists, &mut par] {
                t.update_inner_occupancy();
                t.prune();
            }
        }
        let ot = |t: &OcTree| {
            let mut v = Vec::new();
            t.write_ot(&mut v).unwrap();
            v
        };
        let w = ot(&want);
        prop_assert!(ot(&fused) == w, "fused insertion differs");
        prop_assert!(ot(&lists) == w, "list insertion differs");
        prop_assert!(ot(&par) == w, "parallel insertion from page sets differs");
    }
}
