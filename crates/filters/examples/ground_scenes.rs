//! Generates labelled synthetic VLP-16 scenes, scores the local ground model and single-plane
//! RANSAC on them, and (with `--out DIR`) writes each scene as `DIR/<name>.pcd` (ASCII PCD,
//! x y z) plus `DIR/<name>.labels` (one label per point: 0 ground, k obstacle k),
//! `DIR/<name>.heights` (height of each return above the terrain) and
//! `DIR/<name>.obstacles.json`, so other tools (scripts/bench-filters.sh runs Patchwork++) can
//! be scored on the same scenes.
//!
//! The scenes are the simulator's (`lidarnav-sim`, labelled with its per-return object ids:
//! `sim_*`) and the crate's own synthetic ones (`scene.rs`); `--sim` keeps only the former.
//!
//! `cargo run --release -p lidarnav-filters --example ground_scenes -- [--out DIR] [--json] [--sim]`
use lidarnav_filters::ground::{GroundMethod, GroundParams, GroundSegmenter, LocalGroundParams};
use lidarnav_filters::scene::{generate, score, Scene, SceneParams};
use std::io::Write;

#[path = "../tests/common/sim_scenes.rs"]
mod sim_scenes;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = args
        .iter()
        .position(|a| a == "--out")
        .and_then(|i| args.get(i + 1));
    let json = args.iter().any(|a| a == "--json");
    let sim_only = args.iter().any(|a| a == "--sim");
    let mut rows = Vec::new();
    let mut scenes: Vec<(String, Scene, f32, serde_json::Value)> = Vec::new();
    for spec in sim_scenes::standard_sim_scenes() {
        let s = sim_scenes::sim_scene(&spec);
        let meta = serde_json::json!({
            "seed": spec.seed, "slope_deg": spec.slope_deg, "slope_dir": spec.slope_dir,
            "roughness": spec.roughness, "wavelength": spec.wavelength, "source": "lidarnav-sim",
        });
        scenes.push((spec.name.clone(), s.scene, s.sensor_height, meta));
    }
    if !sim_only {
        for (name, p) in standard_scenes() {
            let meta = serde_json::to_value(&p)?;
            scenes.push((name, generate(&p), p.sensor_height, meta));
        }
    }
    for (name, s, sensor_height, params) in scenes {
        if let Some(dir) = out {
            std::fs::create_dir_all(dir)?;
            let mut f =
                std::io::BufWriter::new(std::fs::File::create(format!("{dir}/{name}.pcd"))?);
            write!(
                f,
                "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n",
                n = s.points.len()
            )?;
            for p in &s.points {
                writeln!(f, "{} {} {}", p[0], p[1], p[2])?;
            }
            let mut l =
                std::io::BufWriter::new(std::fs::File::create(format!("{dir}/{name}.labels"))?);
            for lab in &s.labels {
                writeln!(l, "{lab}")?;
            }
            let mut h =
                std::io::BufWriter::new(std::fs::File::create(format!("{dir}/{name}.heights"))?);
            for v in &s.heights {
                writeln!(h, "{v}")?;
            }
            let meta = serde_json::json!({
                "origin": s.origin, "sensor_height": sensor_height,
                "obstacles": s.obstacles, "params": params,
            });
            std::fs::write(
                format!("{dir}/{name}.obstacles.json"),
                serde_json::to_string_pretty(&meta)?,
            )?;
        }
        for (tag, method, local) in [
            ("local", GroundMethod::Local, LocalGroundParams::default()),
            (
                "local_low",
                GroundMethod::Local,
                LocalGroundParams::keep_low_obstacles(),
            ),
            ("ransac", GroundMethod::Ransac, LocalGroundParams::default()),
        ] {
            let mut gp = GroundParams {
                method,
                local,
                ..Default::default()
            };
            gp.local.origin = s.origin;
            gp.local.sensor_height = sensor_height;
            let mut seg = GroundSegmenter::new(gp)?;
            let mut lab = Vec::new();
            let t0 = std::time::Instant::now();
            seg.segment(&s.points, &mut lab)?;
            let ms = t0.elapsed().as_secs_f64() * 1e3;
            let sc = score(&s, &lab, 0.1, 0.05);
            if let (Some(dir), "local") = (out, tag) {
                // our labels, for analysis next to the truth
                let txt: String = lab.iter().map(|&g| if g { "1\n" } else { "0\n" }).collect();
                std::fs::write(format!("{dir}/{name}.local"), txt)?;
            }
            rows.push(serde_json::json!({
                "scene": name, "method": tag, "ms": ms,
                "points": sc.points, "obstacle_recall": sc.obstacle_recall,
                "ground_precision": sc.ground_precision, "ground_recall": sc.ground_recall,
                "obstacles_seen": sc.obstacles_seen, "obstacles_kept": sc.obstacles_kept,
                "obstacles_kept_share": sc.obstacles_kept_share,
            }));
        }
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "{:<16} {:<9} {:>7} {:>9} {:>9} {:>9} {:>12} {:>7}",
            "scene", "method", "points", "obs.rec", "gnd.prec", "gnd.rec", "obst kept", "ms"
        );
        for r in &rows {
            println!(
                "{:<16} {:<9} {:>7} {:>8.1}% {:>8.1}% {:>8.1}% {:>5}/{:<3} {:>3.0}% {:>6.1}",
                r["scene"].as_str().unwrap_or(""),
                r["method"].as_str().unwrap_or(""),
                r["points"],
                100.0 * r["obstacle_recall"].as_f64().unwrap_or(0.0),
                100.0 * r["ground_precision"].as_f64().unwrap_or(0.0),
                100.0 * r["ground_recall"].as_f64().unwrap_or(0.0),
                r["obstacles_kept"],
                r["obstacles_seen"],
                100.0 * r["obstacles_kept_share"].as_f64().unwrap_or(0.0),
                r["ms"].as_f64().unwrap_or(0.0),
            );
        }
    }
    Ok(())
}

/// The benchmark scenes: flat-rough, and rough on 5° and 10° slopes, three seeds each.
fn standard_scenes() -> Vec<(String, SceneParams)> {
    let mut v = Vec::new();
    for (tag, slope) in [("rough", 0.0f32), ("slope5", 5.0), ("slope10", 10.0)] {
        for seed in 1..=3u64 {
            v.push((
                format!("{tag}_s{seed}"),
                SceneParams {
                    seed,
                    slope_deg: slope,
                    slope_dir: seed as f32 * 1.3,
                    roughness: 0.1,
                    ..Default::default()
                },
            ));
        }
    }
    v
}
