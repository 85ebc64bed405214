//! Diagnostic: runs a batch world for a while and classifies the collision grid's occupied
//! voxels against the simulator's ground truth (terrain height, object shapes).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_core::DVec3;
use lidarnav_experiment::batch::batch_world;
use lidarnav_experiment::truth::TrueBox;
use lidarnav_experiment::{agent_config_for, run_on_the_fly, RunOptions};
use lidarnav_sim::terrain::Terrain;
use lidarnav_sim::World;
use std::collections::BTreeMap;

fn main() {
    let mut args = std::env::args().skip(1);
    let what = args.next().unwrap_or("2".into());
    let t: f64 = args.next().map_or(15.0, |s| s.parse().unwrap());
    let band: Option<f64> = args.next().map(|s| s.parse().unwrap());
    let (sc, seed) = match what.parse::<u64>() {
        Ok(seed) => (batch_world(seed, 2).unwrap().0, seed),
        Err(_) => (
            lidarnav_sim::Scenario::from_toml(&std::fs::read_to_string(&what).unwrap(), &what)
                .unwrap(),
            1,
        ),
    };
    println!(
        "terrain: slope {:?} roughness {:.3} bumps {:?}",
        sc.terrain.slope, sc.terrain.roughness, sc.terrain.bumps
    );
    let mut cfg = agent_config_for(&sc);
    if let Some(b) = band {
        cfg.safety.ground_band_m = b;
    }
    let r = run_on_the_fly(
        &sc,
        cfg,
        &RunOptions {
            seed,
            max_time_s: t,
        },
        &mut |_| Ok(()),
        &mut |_| Ok(()),
        &mut |_, _| {},
    )
    .unwrap();
    let terrain = Terrain::new(&sc.terrain, sc.area);
    let world = World::new(&sc);
    let prims: Vec<_> = (1..=world.object_count() as u16)
        .flat_map(|id| world.object_prims(id).to_vec())
        .collect();
    let a = &r.agent;
    let g = a.checker().grid();
    let gm = a.ground_map();
    let res = g.resolution();
    let fallback = a.pose().map_or(0.0, |(_, p)| p.translation.z);
    // (grid layer) -> (real, false)
    let mut by_layer: BTreeMap<i32, (usize, usize)> = BTreeMap::new();
    // false voxels: bottom of the voxel above the column's highest terrain, in cm bins
    let mut rel: BTreeMap<i32, usize> = BTreeMap::new();
    let mut gm_err: BTreeMap<i32, usize> = BTreeMap::new();
    let mut srcs: BTreeMap<String, usize> = BTreeMap::new();
    for v in g.occupied() {
        let (kg, src) = gm.layer(v[0], v[1], fallback);
        let k = v[2] + kg;
        let (z0, z1) = (k as f64 * res, (k + 1) as f64 * res);
        let (cx, cy) = ((v[0] as f64 + 0.5) * res, (v[1] as f64 + 0.5) * res);
        let vb = TrueBox {
            center: DVec3::new(cx, cy, (z0 + z1) / 2.0),
            half: DVec3::splat(res / 2.0),
            yaw: 0.0,
        };
        let real = prims.iter().any(|p| vb.distance(p) < 0.1);
        let e = by_layer.entry(v[2]).or_default();
        if real {
            e.0 += 1;
        } else {
            e.1 += 1;
            let mut tmax = f64::NEG_INFINITY;
            for a in 0..5 {
                for b in 0..5 {
                    let h = terrain.height(
                        cx + (a as f64 - 2.0) * res / 4.0,
                        cy + (b as f64 - 2.0) * res / 4.0,
                    );
                    tmax = tmax.max(h);
                }
            }
            *rel.entry(((z0 - tmax) * 100.0).floor() as i32 / 2 * 2)
                .or_default() += 1;
            if let Some((h, _)) = gm.height(v[0], v[1]) {
                *gm_err
                    .entry(((h - terrain.height(cx, cy)) * 100.0).round() as i32)
                    .or_default() += 1;
            }
            *srcs.entry(format!("{src:?}")).or_default() += 1;
        }
    }
    println!("occupied grid voxels by grid layer: (real, false) {by_layer:?}");
    println!("false voxels: voxel bottom - highest terrain in column (cm): {rel:?}");
    println!("false voxels: ground map height - true terrain at centre (cm): {gm_err:?}");
    println!("false voxels by ground source: {srcs:?}");
    let m = &r.metrics;
    println!(
        "{:?} waypoints {} collisions {} events {:?}",
        r.metrics.final_state,
        r.metrics.waypoints_reached,
        r.metrics.collisions,
        r.metrics
            .events
            .iter()
            .filter(|e| e.kind == lidarnav_autonomy::EventKind::Stop)
            .take(3)
            .collect::<Vec<_>>()
    );
    println!(
        "points: in {} obstacle {} ground {} demoted {}; state {:?}",
        m.points_in, m.points_obstacle, m.points_ground, m.points_demoted, m.final_state
    );
}
