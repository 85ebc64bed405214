//! Diagnostic: the heights of the loop's obstacle points above the local ground, for points
//! on true obstacles and for false ones (the simulator's ground truth decides).
//! `obstacle_points batch:SEED|FILE.toml SECONDS`
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_core::DVec3;
use lidarnav_experiment::batch::batch_world;
use lidarnav_experiment::truth::TrueBox;
use lidarnav_experiment::{agent_config_for, run_on_the_fly, RunOptions};
use lidarnav_sim::terrain::Terrain;
use lidarnav_sim::{Scenario, World};
use std::collections::{BTreeMap, HashMap};

fn hist(name: &str, v: &mut [f64]) {
    v.sort_by(f64::total_cmp);
    let q = |f: f64| {
        if v.is_empty() {
            f64::NAN
        } else {
            v[((v.len() - 1) as f64 * f) as usize]
        }
    };
    let mut h: BTreeMap<i32, usize> = BTreeMap::new();
    for x in v.iter() {
        *h.entry((x * 100.0).floor().clamp(-20.0, 30.0) as i32)
            .or_default() += 1;
    }
    println!(
        "{name}: n {} p1 {:.3} p5 {:.3} p50 {:.3} p95 {:.3} p99 {:.3}\n   cm: {h:?}",
        v.len(),
        q(0.01),
        q(0.05),
        q(0.5),
        q(0.95),
        q(0.99)
    );
}

fn main() {
    let mut args = std::env::args().skip(1);
    let what = args.next().unwrap_or("batch:2".into());
    let t: f64 = args.next().map_or(15.0, |s| s.parse().unwrap());
    let sc = if let Some(s) = what.strip_prefix("batch:") {
        batch_world(s.parse().unwrap(), 2).unwrap().0
    } else {
        Scenario::from_toml(&std::fs::read_to_string(&what).unwrap(), &what).unwrap()
    };
    let terrain = Terrain::new(&sc.terrain, sc.area);
    let world = World::new(&sc);
    let prims: Vec<_> = (1..=world.object_count() as u16)
        .flat_map(|id| world.object_prims(id).to_vec())
        .collect();
    let cfg = agent_config_for(&sc);
    let res = cfg.map.resolution_m;
    // per column: min and (sum, n) of the chain's ground points
    let mut gmin: HashMap<(i32, i32), f32> = HashMap::new();
    let mut amin: HashMap<(i32, i32), f32> = HashMap::new();
    let (mut f_mean, mut f_min3, mut f_true, mut f_amin3) = (vec![], vec![], vec![], vec![]);
    let (mut r_mean, mut r_min3, mut r_true, mut r_amin3) = (vec![], vec![], vec![], vec![]);
    let col = |x: f32, y: f32| {
        (
            (f64::from(x) / res).floor() as i32,
            (f64::from(y) / res).floor() as i32,
        )
    };
    let mut obs = |v: &lidarnav_experiment::TickView| {
        if v.new_points.is_empty() {
            return Ok(());
        }
        let (o, g) = v.agent.last_update_points();
        for p in g {
            let c = col(p[0], p[1]);
            let e = gmin.entry(c).or_insert(f32::INFINITY);
            *e = e.min(p[2]);
        }
        for p in o.iter().chain(g.iter()) {
            let c = col(p[0], p[1]);
            let e = amin.entry(c).or_insert(f32::INFINITY);
            *e = e.min(p[2]);
        }
        let gm = v.agent.ground_map();
        // A point's true height above the terrain and its distance to the nearest object.
        let truth = |p: &[f32; 3]| {
            let (x, y, z) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let b = TrueBox {
                center: DVec3::new(x, y, z),
                half: DVec3::ZERO,
                yaw: 0.0,
            };
            let d = prims
                .iter()
                .map(|q| b.distance(q))
                .fold(f64::INFINITY, f64::min);
            (z, z - terrain.height(x, y), d)
        };
        for p in g {
            let (z, th, d) = truth(p);
            if th >= 0.03 && d < 0.05 {
                let (i, j) = col(p[0], p[1]);
                let mean = gm.height(i, j).map_or(f64::NAN, |(h, _)| z - h);
                eprintln!("object point mapped as ground: true height {th:.3}, above column mean {mean:.3}");
            }
        }
        for p in o {
            let (z, th, d) = truth(p);
            let (i, j) = col(p[0], p[1]);
            let mean = gm.height(i, j).map(|(h, _)| z - h);
            let m3 = |m: &HashMap<(i32, i32), f32>| {
                let mut mn = f32::INFINITY;
                for di in -1..=1 {
                    for dj in -1..=1 {
                        if let Some(&h) = m.get(&(i + di, j + dj)) {
                            mn = mn.min(h);
                        }
                    }
                }
                mn.is_finite().then(|| z - f64::from(mn))
            };
            let (min3, amin3) = (m3(&gmin), m3(&amin));
            if d > 0.1 && th < 0.03 {
                f_true.push(th);
                f_mean.extend(mean);
                f_min3.extend(min3);
                f_amin3.extend(amin3);
            } else if d < 0.05 && th >= 0.05 {
                r_true.push(th);
                r_mean.extend(mean);
                r_min3.extend(min3);
                r_amin3.extend(amin3);
            }
        }
        Ok(())
    };
    let r = run_on_the_fly(
        &sc,
        cfg,
        &RunOptions {
            seed: 1,
            max_time_s: t,
        },
        &mut |_| Ok(()),
        &mut obs,
        &mut |_, _| {},
    )
    .unwrap();
    println!("state {:?}", r.metrics.final_state);
    hist("FALSE obstacle points: true height", &mut f_true);
    hist("FALSE: z - ground map column mean", &mut f_mean);
    hist("FALSE: z - min chain ground 3x3", &mut f_min3);
    hist("FALSE: z - min all points 3x3", &mut f_amin3);
    hist("REAL (>=5cm) obstacle points: true height", &mut r_true);
    hist("REAL: z - ground map column mean", &mut r_mean);
    hist("REAL: z - min chain ground 3x3", &mut r_min3);
    hist("REAL: z - min all points 3x3", &mut r_amin3);
}
