//! Judges a written map against a scenario's true objects and terrain.
//! `cargo run --example map_quality -p lidarnav-experiment -- SCENARIO MAP.bt [TRACK_FROM_METRICS]`
use lidarnav_experiment::map_quality::{judge, QualityParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let sc = lidarnav_sim::load_scenario(&args[1], 1)?;
    let tree =
        lidarnav_octree::OcTree::read_bt(std::io::BufReader::new(std::fs::File::open(&args[2])?))?;
    let mut from: Vec<[f64; 2]> = vec![[sc.mission.start[0], sc.mission.start[1]]];
    from.extend(sc.mission.waypoints.iter().copied());
    let q = judge(&tree, &sc, QualityParams::default(), &from);
    println!("{}", serde_json::to_string_pretty(&q)?);
    let mut hist = std::collections::BTreeMap::new();
    for r in &q.false_ranges {
        *hist.entry((*r / 5.0) as i64 * 5).or_insert(0usize) += 1;
    }
    println!("false voxels by range from start (5 m bins): {hist:?}");
    for (c, r) in q.false_voxels.iter().zip(&q.false_ranges).take(40) {
        println!("  false {:.2} {:.2} {:.2}  r={:.1}", c[0], c[1], c[2], r);
    }
    Ok(())
}
