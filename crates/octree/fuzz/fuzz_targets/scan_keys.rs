#![no_main]
//! `compute_update` (rays walked two at a time, paged bitmaps) must give exactly the voxel
//! sets of the one-ray-at-a-time `compute_ray_keys`: free = union of all rays' keys minus
//! the occupied end voxels, occupied = the end voxels, for any finite points. Then the
//! parallel tree update of those keys (split at a depth chosen by the input, on rayon's
//! global pool) and the sequential `insert_point_cloud` (which reads the keys straight out
//! of its page sets) and the parallel insertion (rays cast into per-thread page sets,
//! merged, the tree updated from the pages in subtrees of a depth chosen by the input)
//! must build the same tree as the sequential walk, over two scans.
use libfuzzer_sys::fuzz_target;
use lidarnav_octree::{compute_ray_keys, InsertOptions, KeyMap, OcTree};

fuzz_target!(|data: &[u8]| {
    let mut f = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
    let mut next = || f.next();
    let (Some(r), Some(ox), Some(oy), Some(oz)) = (next(), next(), next(), next()) else {
        return;
    };
    let res = [0.05, 0.1, 0.2, 1.0][(r.to_bits() & 3) as usize];
    let origin = [ox, oy, oz];
    let mut points = Vec::new();
    while let (Some(x), Some(y), Some(z)) = (next(), next(), next()) {
        points.push([x, y, z]);
        if points.len() == 64 {
            break;
        }
    }
    // finite and not too far, so that a ray stays short enough to fuzz quickly
    let ok = |p: &[f32; 3]| p.iter().all(|c| c.is_finite() && c.abs() <= 200.0);
    if !ok(&origin) || !points.iter().all(ok) {
        return;
    }
    let Ok(tree) = OcTree::new(res) else {
        return;
    };
    let keys = tree.compute_update(&points, origin, -1.0, false, 1);

    let km = KeyMap::new(res);
    let mut occ: Vec<u64> = points
        .iter()
        .filter_map(|&p| km.point_to_key(p))
        .map(|k| k.morton())
        .collect();
    occ.sort_unstable();
    occ.dedup();
    let mut free = Vec::new();
    let mut oob = 0;
    for &p in &points {
        if !compute_ray_keys(&km, origin, p, |k| free.push(k.morton())) {
            oob += 1;
        }
    }
    free.sort_unstable();
    free.dedup();
    free.retain(|m| occ.binary_search(m).is_err());
    assert_eq!(keys.occupied, occ);
    assert_eq!(keys.free, free);
    assert_eq!(keys.rays_out_of_bounds, oob);

    let target = [1usize, 8, 64, 1 << 20][(r.to_bits() >> 2 & 3) as usize];
    let lazy = r.to_bits() >> 4 & 1 == 1;
    let reserve = [None, Some(0), Some(16), Some(100)][(r.to_bits() >> 5 & 3) as usize];
    let (Ok(mut a), Ok(mut b), Ok(mut c), Ok(mut d)) = (
        OcTree::new(res),
        OcTree::new(res),
        OcTree::new(res),
        OcTree::new(res),
    ) else {
        return;
    };
    a.enable_change_detection(true);
    b.enable_change_detection(true);
    c.enable_change_detection(true);
    d.enable_change_detection(true);
    let chunk = [1usize, 5, 64, 2048][(r.to_bits() >> 7 & 3) as usize];
    let opts = InsertOptions {
        max_range: -1.0,
        lazy,
        discretize: false,
        threads: 2,
    };
    for _ in 0..2 {
        a.apply_scan_keys(&keys, lazy);
        b.apply_scan_keys_parallel(&keys, lazy, target, reserve);
        // the sequential insertion, which walks the tree straight out of its page sets
        let st = c.insert_point_cloud(&points, origin, -1.0, lazy, false);
        assert_eq!(
            (st.free, st.occupied),
            (keys.free.len(), keys.occupied.len())
        );
        let st = d.insert_point_cloud_parallel(&points, origin, opts, chunk, Some(target), reserve);
        assert_eq!(
            (st.free, st.occupied),
            (keys.free.len(), keys.occupied.len())
        );
        assert_eq!(a.size(), b.size());
        assert_eq!(a.size(), c.size());
        assert_eq!(a.size(), d.size());
        assert_eq!(a.changed_keys(), b.changed_keys());
        assert_eq!(a.changed_keys(), c.changed_keys());
        assert_eq!(a.changed_keys(), d.changed_keys());
    }
    let (mut oa, mut ob, mut oc, mut od) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    assert!(
        a.write_ot(&mut oa).is_ok()
            && b.write_ot(&mut ob).is_ok()
            && c.write_ot(&mut oc).is_ok()
            && d.write_ot(&mut od).is_ok()
    );
    assert!(oa == ob, "parallel update built another tree");
    assert!(oa == oc, "the fused insertion built another tree");
    assert!(oa == od, "the parallel insertion from page sets built another tree");
});
