//! Map quality against the ground truth: what a written map holds in the vehicle's height band,
//! judged by the simulator's true objects and terrain (never by the map itself).
//!
//! Every occupied leaf is expanded to voxels of the map's resolution (a pruned 0.4 m leaf is
//! eight 0.2 m voxels), so counts do not depend on pruning. A voxel is *in the band* when its
//! z-interval overlaps `[h, h + band]` above the true terrain height `h` at its centre; it is
//! *false* when its centre lies farther than `false_distance_m` from every true object (inside
//! an object is distance 0); it is *below the terrain* when its top lies a whole voxel or more
//! below `h`. A true object is *in the map* when some occupied voxel in the band lies within
//! `found_distance_m` of it; objects that rise less than `min_height_m` above the terrain, or
//! have no part in the band, are reported but not required. The terrain's kerbs (steps of the
//! ground, e.g. the 12 cm kerb of `park`) are true obstacles too: each is judged as an object
//! named `kerb N` (its raised strip), so a voxel on a kerb is neither false nor unexplained.
//! A false voxel whose centre lies within a mover's radius plus the false distance of the
//! mover's path (horizontally) is a *ghost*: what a walking person left in the map — unless
//! it lies that close to where a mover stood in the last second before the map's time
//! (`judge_at`): that is the person, still there or just gone (counted in `people_in_map`,
//! not as false).
use lidarnav_core::DVec3;
use lidarnav_octree::OcTree;
use lidarnav_sim::scenario::{Kerb, Scenario};
use lidarnav_sim::world::{Prim, World};
use serde::Serialize;

/// The thresholds of the judgement.
#[derive(Clone, Copy, Debug)]
pub struct QualityParams {
    /// Height of the vehicle band above the terrain, m.
    pub band_m: f64,
    /// A voxel farther than this from every object is false, m.
    pub false_distance_m: f64,
    /// An object is found when an occupied voxel in the band is this close, m.
    pub found_distance_m: f64,
    /// Objects lower than this are not required to be in the map, m.
    pub min_height_m: f64,
}

impl Default for QualityParams {
    fn default() -> Self {
        QualityParams {
            band_m: 0.7,
            false_distance_m: 0.3,
            found_distance_m: 0.3,
            min_height_m: 0.05,
        }
    }
}

/// One true object and whether the map has it.
#[derive(Clone, Debug, Serialize)]
pub struct ObjectInMap {
    pub name: String,
    /// Highest point above the terrain within the band, m.
    pub height_m: f64,
    /// Whether the object must be in the map (tall enough, inside the band).
    pub required: bool,
    pub found: bool,
    /// Occupied voxels in the band within the found distance.
    pub voxels: usize,
}

/// The map-quality figures of one map.
#[derive(Clone, Debug, Default, Serialize)]
pub struct MapQuality {
    /// Occupied voxels (at the map's resolution) in the vehicle's height band.
    pub occupied_in_band: usize,
    /// Of those, farther than the false distance from every true object.
    pub false_in_band: usize,
    /// False voxels whose centre lies inside the scenario's area.
    pub false_inside_area: usize,
    /// Occupied voxels whose top lies a whole voxel or more below the terrain.
    pub below_terrain: usize,
    /// Required objects not in the map.
    pub missed_objects: usize,
    /// False voxels along a mover's path (see the module's documentation): ghosts of people.
    /// Voxels at the map's resolution, so never fewer than the occupied leaves they make.
    pub ghosts: usize,
    /// Occupied voxels in the band where a mover stood in the last second before the map's
    /// time: people still there (or just gone).
    pub people_in_map: usize,
    pub objects: Vec<ObjectInMap>,
    /// Centres of the false voxels (for figures), at most `MAX_LISTED`.
    #[serde(skip)]
    pub false_voxels: Vec<[f64; 3]>,
    /// Range of each false voxel from the nearest of `from` points (e.g. the driven track), m;
    /// same order as `false_voxels`.
    #[serde(skip)]
    pub false_ranges: Vec<f64>,
    /// Centres of the ghost voxels (for figures), at most `MAX_LISTED`.
    #[serde(skip)]
    pub ghost_voxels: Vec<[f64; 3]>,
}

/// How many false voxels are listed for figures.
pub const MAX_LISTED: usize = 100_000;

/// Distance from `q` to a primitive, 0 inside it.
pub fn prim_distance(p: &Prim, q: DVec3) -> f64 {
    match *p {
        Prim::Box { c, half, cos, sin } => {
            let rel = q - c;
            let l = DVec3::new(cos * rel.x + sin * rel.y, -sin * rel.x + cos * rel.y, rel.z);
            (l.abs() - half).max(DVec3::ZERO).length()
        }
        Prim::Cylinder { x, y, r, z0, z1 } => {
            let rad = ((q.x - x).powi(2) + (q.y - y).powi(2)).sqrt() - r;
            let hz = (q.z - 0.5 * (z0 + z1)).abs() - 0.5 * (z1 - z0);
            (rad.max(0.0).powi(2) + hz.max(0.0).powi(2)).sqrt()
        }
        Prim::Sphere { c, r } => ((q - c).length() - r).max(0.0),
    }
}

/// Distance from `q` to the raised strip of kerb `k` (its top is the terrain there, which
/// includes the kerb's height), 0 on or in it.
fn kerb_distance(world: &World, k: &Kerb, q: DVec3) -> f64 {
    let (a, b) = (k.from, k.to);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((q.x - a[0]) * dx + (q.y - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (px, py) = (a[0] + t * dx, a[1] + t * dy);
    let horizontal = ((q.x - px).hypot(q.y - py) - 0.5 * k.width).max(0.0);
    let top = world.terrain.height(px, py);
    let vertical = (q.z - top).max(0.0);
    horizontal.hypot(vertical)
}

/// A mover's path and the reach around it within which a false voxel is its ghost.
type MoverPath<'a> = (&'a [[f64; 2]], f64);

/// Horizontal distance from `q` to the polyline `path`, m.
fn path_distance(path: &[[f64; 2]], q: [f64; 2]) -> f64 {
    if path.len() == 1 {
        return (q[0] - path[0][0]).hypot(q[1] - path[0][1]);
    }
    path.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l2 = dx * dx + dy * dy;
            let t = if l2 > 0.0 {
                (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (q[0] - a[0] - t * dx).hypot(q[1] - a[1] - t * dy)
        })
        .fold(f64::INFINITY, f64::min)
}

/// The vertical extent of a primitive.
fn prim_z(p: &Prim) -> (f64, f64) {
    match *p {
        Prim::Box { c, half, .. } => (c.z - half.z, c.z + half.z),
        Prim::Cylinder { z0, z1, .. } => (z0, z1),
        Prim::Sphere { c, r } => (c.z - r, c.z + r),
    }
}

/// A horizontal point of the primitive (for the terrain height under it).
fn prim_xy(p: &Prim) -> (f64, f64) {
    match *p {
        Prim::Box { c, .. } | Prim::Sphere { c, .. } => (c.x, c.y),
        Prim::Cylinder { x, y, .. } => (x, y),
    }
}

/// Judges `tree` against the true world of `sc`. `from` are points (x, y) the ranges of false
/// voxels are measured from (the driven track; empty: ranges are NaN).
pub fn judge(tree: &OcTree, sc: &Scenario, params: QualityParams, from: &[[f64; 2]]) -> MapQuality {
    judge_at(tree, sc, params, from, None)
}

/// [`judge`] for a map of simulation time `t` (s): voxels where a mover stands then are the
/// person, not a ghost (`None`: every voxel along a path is a ghost).
pub fn judge_at(
    tree: &OcTree,
    sc: &Scenario,
    params: QualityParams,
    from: &[[f64; 2]],
    t: Option<f64>,
) -> MapQuality {
    let world = World::new(sc);
    let res = tree.resolution();
    let n_obj = world.object_count();
    let mut objects: Vec<ObjectInMap> = (0..n_obj)
        .map(|i| {
            let prims = world.object_prims(lidarnav_sim::scenario::Scenario::object_id(i));
            let mut height: f64 = 0.0;
            for p in prims {
                let (x, y) = prim_xy(p);
                let h = world.terrain.height(x, y);
                let (z0, z1) = prim_z(p);
                if z0 < h + params.band_m {
                    height = height.max(z1.min(h + params.band_m) - h);
                }
            }
            ObjectInMap {
                name: sc
                    .objects
                    .get(i)
                    .map(|o| o.name.clone())
                    .unwrap_or_default(),
                height_m: height,
                required: height >= params.min_height_m,
                found: false,
                voxels: 0,
            }
        })
        .collect();
    let kerbs = &sc.terrain.kerbs;
    for (i, k) in kerbs.iter().enumerate() {
        let height = k.height.min(params.band_m);
        objects.push(ObjectInMap {
            name: format!("kerb {}", i + 1),
            height_m: height,
            required: height >= params.min_height_m,
            found: false,
            voxels: 0,
        });
    }
    let mut q = MapQuality::default();
    let (amin, amax) = (sc.area.min, sc.area.max);
    let movers: Vec<MoverPath> = sc
        .movers
        .iter()
        .filter(|m| !m.path.is_empty())
        .map(|m| (m.path.as_slice(), m.radius + params.false_distance_m))
        .collect();
    // where each mover stood in the last second before `t` (a map cannot have cleared a
    // place the person left a moment ago)
    let standing: Vec<([f64; 2], f64)> = match t {
        Some(t) => sc
            .movers
            .iter()
            .filter(|m| !m.path.is_empty())
            .flat_map(|m| {
                (0..=4).map(move |k| {
                    let (x, y) = lidarnav_sim::world::mover_xy(m, t - 0.25 * f64::from(k));
                    ([x, y], m.radius + params.false_distance_m)
                })
            })
            .collect(),
        None => Vec::new(),
    };
    for leaf in tree.occupied_leaves() {
        let n = 1usize << (16 - u32::from(leaf.depth));
        let base = leaf.min_key.0;
        for dx in 0..n {
            for dy in 0..n {
                for dz in 0..n {
                    let k = [
                        f64::from(base[0]) + dx as f64,
                        f64::from(base[1]) + dy as f64,
                        f64::from(base[2]) + dz as f64,
                    ];
                    // voxel centre: OctoMap's keyToCoord at depth 16
                    let c = k.map(|v| (v - 32768.0 + 0.5) * res);
                    judge_voxel(
                        &world,
                        kerbs,
                        &mut objects,
                        &mut q,
                        params,
                        res,
                        c,
                        from,
                        (amin, amax),
                        (&movers, &standing),
                    );
                }
            }
        }
    }
    q.missed_objects = objects.iter().filter(|o| o.required && !o.found).count();
    q.objects = objects;
    q
}

#[allow(clippy::too_many_arguments)]
fn judge_voxel(
    world: &World,
    kerbs: &[Kerb],
    objects: &mut [ObjectInMap],
    q: &mut MapQuality,
    params: QualityParams,
    res: f64,
    c: [f64; 3],
    from: &[[f64; 2]],
    (amin, amax): ([f64; 2], [f64; 2]),
    (movers, standing): (&[MoverPath], &[([f64; 2], f64)]),
) {
    let h = world.terrain.height(c[0], c[1]);
    let (z0, z1) = (c[2] - res / 2.0, c[2] + res / 2.0);
    if z1 <= h - res + 1e-9 {
        q.below_terrain += 1;
        return;
    }
    if !(z0 < h + params.band_m && z1 > h) {
        return;
    }
    q.occupied_in_band += 1;
    if standing
        .iter()
        .any(|(s, reach)| (s[0] - c[0]).hypot(s[1] - c[1]) <= *reach)
    {
        q.people_in_map += 1;
        return;
    }
    let p = DVec3::new(c[0], c[1], c[2]);
    let mut nearest = f64::INFINITY;
    let n_obj = objects.len() - kerbs.len();
    for (i, o) in objects.iter_mut().enumerate() {
        let d = match i.checked_sub(n_obj).and_then(|k| kerbs.get(k)) {
            Some(k) => kerb_distance(world, k, p),
            None => world
                .object_prims(lidarnav_sim::scenario::Scenario::object_id(i))
                .iter()
                .map(|pr| prim_distance(pr, p))
                .fold(f64::INFINITY, f64::min),
        };
        if d <= params.found_distance_m {
            o.found = true;
            o.voxels += 1;
        }
        nearest = nearest.min(d);
    }
    if nearest > params.false_distance_m {
        q.false_in_band += 1;
        if movers
            .iter()
            .any(|(path, reach)| path_distance(path, [c[0], c[1]]) <= *reach)
        {
            q.ghosts += 1;
            if q.ghost_voxels.len() < MAX_LISTED {
                q.ghost_voxels.push(c);
            }
        }
        if (amin[0]..=amax[0]).contains(&c[0]) && (amin[1]..=amax[1]).contains(&c[1]) {
            q.false_inside_area += 1;
        }
        if q.false_voxels.len() < MAX_LISTED {
            q.false_voxels.push(c);
            let r = from
                .iter()
                .map(|f| ((f[0] - c[0]).powi(2) + (f[1] - c[1]).powi(2)).sqrt())
                .fold(f64::NAN, f64::min);
            q.false_ranges.push(r);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const SCENE: &str = r#"
name = "judge"
[area]
min = [-5.0, -5.0]
max = [5.0, 5.0]
[[objects]]
name = "box"
[objects.shape]
kind = "box"
center = [2.0, 0.0]
size = [0.4, 0.4, 0.3]
[[objects]]
name = "pebble"
[objects.shape]
kind = "box"
center = [-2.0, 0.0]
size = [0.2, 0.2, 0.03]
"#;

    fn hit(t: &mut OcTree, p: [f32; 3]) {
        for _ in 0..3 {
            assert!(t.update_point(p, 0.85, false));
        }
    }

    #[test]
    fn judges_false_voxels_found_objects_and_the_ground() {
        let sc = Scenario::from_toml(SCENE, "test").unwrap();
        let mut t = OcTree::new(0.2).unwrap();
        // on the box, 0.5 m beside it (false), far away (false, outside the area), a voxel
        // whose top lies a whole voxel below the ground, and one above the band (ignored)
        hit(&mut t, [2.05, 0.05, 0.1]);
        hit(&mut t, [2.75, 0.05, 0.1]);
        hit(&mut t, [20.1, 0.1, 0.3]);
        hit(&mut t, [0.1, 0.1, -0.3]);
        hit(&mut t, [0.1, 0.1, 1.5]);
        let q = judge(&t, &sc, QualityParams::default(), &[[0.0, 0.0]]);
        assert_eq!(q.occupied_in_band, 3);
        assert_eq!(q.false_in_band, 2);
        assert_eq!(q.false_inside_area, 1);
        assert_eq!(q.below_terrain, 1);
        assert!(q.objects[0].found && q.objects[0].required);
        // the 3 cm pebble is not required, and not found
        assert!(!q.objects[1].required && !q.objects[1].found);
        assert_eq!(q.missed_objects, 0);
        assert!((q.false_ranges[0] - 2.75f64.hypot(0.1)).abs() < 0.2);
        // without the box's voxel the box is missed
        let mut t2 = OcTree::new(0.2).unwrap();
        hit(&mut t2, [2.75, 0.05, 0.1]);
        let q2 = judge(&t2, &sc, QualityParams::default(), &[]);
        assert_eq!(q2.missed_objects, 1);
        assert!(q2.false_ranges[0].is_nan());
    }

    #[test]
    fn a_kerb_is_a_true_obstacle() {
        let scene = format!(
            "{SCENE}\n[terrain]\nkerbs = [{{ from = [-4.0, 3.0], to = [4.0, 3.0], width = 0.3, height = 0.12 }}]\n"
        );
        let sc = Scenario::from_toml(&scene, "test").unwrap();
        let mut t = OcTree::new(0.2).unwrap();
        // on the kerb, at its face (the voxel's centre beside it), and a metre from it
        hit(&mut t, [0.1, 3.05, 0.1]);
        hit(&mut t, [1.1, 2.75, 0.1]);
        hit(&mut t, [0.1, 1.9, 0.1]);
        let q = judge(&t, &sc, QualityParams::default(), &[]);
        assert_eq!(q.occupied_in_band, 3);
        assert_eq!(q.false_in_band, 1, "{:?}", q.false_voxels);
        let k = q.objects.iter().find(|o| o.name == "kerb 1").unwrap();
        assert!(k.required && k.found && k.voxels == 2, "{k:?}");
        // without the kerb's voxels it is missed
        let mut t2 = OcTree::new(0.2).unwrap();
        hit(&mut t2, [2.05, 0.05, 0.1]);
        let q2 = judge(&t2, &sc, QualityParams::default(), &[]);
        assert_eq!(q2.missed_objects, 1);
    }

    #[test]
    fn pruned_leaves_count_per_voxel() {
        let sc = Scenario::from_toml(SCENE, "test").unwrap();
        let mut t = OcTree::new(0.2).unwrap();
        // a whole 0.4 m cube far from everything: 8 voxels once pruned
        for x in [10.1f32, 10.3] {
            for y in [10.1f32, 10.3] {
                for z in [0.1f32, 0.3] {
                    hit(&mut t, [x, y, z]);
                }
            }
        }
        t.prune();
        assert!(t.num_leaf_nodes() < 8);
        let q = judge(&t, &sc, QualityParams::default(), &[]);
        assert_eq!(q.false_in_band, 8);
    }

    #[test]
    fn false_voxels_along_a_movers_path_are_ghosts() {
        let scene =
            format!("{SCENE}\n[[movers]]\nname = \"walker\"\npath = [[-4.0, -3.0], [4.0, -3.0]]\n");
        let sc = Scenario::from_toml(&scene, "test").unwrap();
        let mut t = OcTree::new(0.2).unwrap();
        // on the walker's path, 0.4 m beside it (within radius 0.25 + 0.3), 1 m from it, and on
        // the box (a true object: never a ghost, even on a path)
        hit(&mut t, [0.1, -2.95, 0.3]);
        hit(&mut t, [1.1, -2.55, 0.3]);
        hit(&mut t, [0.1, -1.95, 0.3]);
        hit(&mut t, [2.05, 0.05, 0.1]);
        let q = judge(&t, &sc, QualityParams::default(), &[]);
        assert_eq!(q.false_in_band, 3);
        assert_eq!(q.ghosts, 2, "{:?}", q.ghost_voxels);
        // where the walker stands at the map's time it is the walker (t = 0: at (−4, −3))
        hit(&mut t, [-3.9, -2.9, 0.5]);
        let q = judge_at(&t, &sc, QualityParams::default(), &[], Some(0.0));
        assert_eq!((q.ghosts, q.people_in_map, q.false_in_band), (2, 1, 3));
        assert_eq!(judge(&t, &sc, QualityParams::default(), &[]).ghosts, 3);
        assert_eq!(path_distance(&[[0.0, 0.0], [2.0, 0.0]], [3.0, 0.0]), 1.0);
        assert_eq!(path_distance(&[[0.0, 0.0]], [0.0, -2.0]), 2.0);
    }
}
