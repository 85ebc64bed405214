//! What moving people leave in the on-the-fly map: runs a scenario's mission and judges the
//! final map's ghosts (false voxels along a mover's path, see `map_quality`), by height above
//! the terrain and by occupancy, with every true object's verdict.
//!
//! `cargo run --example ghosts -p lidarnav-experiment -- SCENARIO [SEED] [MAX_TIME_S] [KEY=VALUE…]`
//! with keys `clear_m` (`MapConfig::no_return_clear_m`), `protect` (`floor_protect_m`),
//! `monitor` (0/1).
use lidarnav_experiment::{agent_config_for, run_on_the_fly, RunOptions};
use std::collections::BTreeMap;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("park", String::as_str);
    let seed: u64 = args.get(2).map_or(Ok(1), |s| s.parse())?;
    let max_time: f64 = args.get(3).map_or(Ok(240.0), |s| s.parse())?;
    let sc = lidarnav_sim::load_scenario(name, seed)?;
    let mut cfg = agent_config_for(&sc);
    for kv in args.iter().skip(4) {
        let (k, v) = kv.split_once('=').ok_or("KEY=VALUE")?;
        let v: f64 = v.parse()?;
        match k {
            "clear_m" => cfg.map.no_return_clear_m = v,
            "miss_p" => cfg.map.no_return_miss_p = v,
            "protect" => cfg.map.floor_protect_m = v,
            "monitor" => cfg.safety.monitor.enabled = v != 0.0,
            _ => return Err(format!("unknown key {k}").into()),
        }
    }
    let r = run_on_the_fly(
        &sc,
        cfg,
        &RunOptions {
            seed,
            max_time_s: max_time,
        },
        &mut |_| Ok(()),
        &mut |_| Ok(()),
        &mut |_, _| {},
    )?;
    let m = &r.metrics;
    let q = &m.map_quality;
    println!(
        "{name} seed {seed}: {} of {} waypoints, {} collisions, {:.1} s, monitor {} stops {:.1} s \
         waited {:.2} ms/s; map: {} in band, {} false, {} ghosts, {} missed objects",
        m.waypoints_reached,
        m.waypoints_total,
        m.collisions,
        m.mission_time_s,
        m.monitor_stops,
        m.monitor_wait_s,
        m.monitor_ms_per_s,
        q.occupied_in_band,
        q.false_in_band,
        q.ghosts,
        q.missed_objects
    );
    println!(
        "map update p50 {:.2} p99 {:.2} ms; reaction p99 {:.1} ms; {} clearing rays",
        m.map_update_ms.p50_ms,
        m.map_update_ms.p99_ms,
        m.reaction_ms.p99_ms,
        r.agent.metrics().no_return_rays
    );
    let world = lidarnav_sim::World::new(&sc);
    let tree = r.agent.tree();
    let confirmed = 2.0f32;
    let mut by_height: BTreeMap<i64, (usize, usize)> = BTreeMap::new();
    for c in &q.ghost_voxels {
        let h = c[2] - world.terrain.height(c[0], c[1]);
        let l = tree
            .search_point([c[0] as f32, c[1] as f32, c[2] as f32])
            .map_or(0.0, |n| n.log_odds);
        let e = by_height.entry((h / 0.2).floor() as i64).or_default();
        if l >= confirmed {
            e.1 += 1;
        } else {
            e.0 += 1;
        }
    }
    println!(
        "ghost voxels by height above the terrain (0.2 m layers): (unconfirmed, log-odds ≥ 2)"
    );
    for (k, (u, c)) in &by_height {
        println!(
            "  {:.1}–{:.1} m: {u} + {c}",
            *k as f64 * 0.2,
            (*k + 1) as f64 * 0.2
        );
    }
    for o in &q.objects {
        if o.required {
            println!(
                "  {:>20} {:.2} m tall: {} ({} voxels)",
                o.name,
                o.height_m,
                if o.found { "in the map" } else { "MISSING" },
                o.voxels
            );
        }
    }
    Ok(())
}
