//! Ground segmentation scored against the simulator's own per-return labels (`lidarnav-sim`):
//! one VLP-16 revolution each on rough (±10 cm) flat, 5° and 10° terrain among boxes
//! 10 cm – 2 m (nine scenes, `common::sim_scenes::standard_sim_scenes`).
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use common::sim_scenes::{sim_scene, standard_sim_scenes, SimScene};
use lidarnav_filters::ground::{GroundMethod, GroundParams, GroundSegmenter, LocalGroundParams};
use lidarnav_filters::scene::{score, GroundScore};

fn run(s: &SimScene, method: GroundMethod, local: LocalGroundParams) -> GroundScore {
    let mut gp = GroundParams {
        method,
        local,
        ..Default::default()
    };
    gp.local.origin = s.scene.origin;
    gp.local.sensor_height = s.sensor_height;
    let mut seg = GroundSegmenter::new(gp).unwrap();
    let mut lab = Vec::new();
    seg.segment(&s.scene.points, &mut lab).unwrap();
    score(&s.scene, &lab, 0.1, 0.05)
}

/// Totals over the scenes: (obstacles kept, obstacles seen, mean ground precision, mean
/// obstacle-point recall, mean ground recall).
#[derive(Debug, Default)]
struct Total {
    kept: usize,
    seen: usize,
    precision: f64,
    obstacle_recall: f64,
    ground_recall: f64,
}

fn totals(scenes: &[SimScene], method: GroundMethod, local: &LocalGroundParams) -> Total {
    let mut t = Total::default();
    for s in scenes {
        let sc = run(s, method, local.clone());
        t.kept += sc.obstacles_kept;
        t.seen += sc.obstacles_seen;
        t.precision += sc.ground_precision / scenes.len() as f64;
        t.obstacle_recall += sc.obstacle_recall / scenes.len() as f64;
        t.ground_recall += sc.ground_recall / scenes.len() as f64;
    }
    t
}

#[test]
fn sim_scenes_are_labelled_by_the_simulator() {
    let s = sim_scene(&standard_sim_scenes()[0]);
    let sc = &s.scene;
    assert!(sc.points.len() > 10_000, "{} points", sc.points.len());
    assert_eq!(sc.points.len(), sc.labels.len());
    assert_eq!(sc.points.len(), sc.heights.len());
    // Ground returns lie on the terrain within the range noise (σ = 3 cm along the ray).
    for (h, l) in sc.heights.iter().zip(&sc.labels) {
        if *l == 0 {
            assert!(h.abs() < 0.15, "ground return {h} m off the terrain");
        }
    }
    assert!(sc.labels.iter().any(|&l| l > 0), "no obstacle returns");
    assert!(
        (0.3..0.7).contains(&s.sensor_height),
        "sensor height {}",
        s.sensor_height
    );
}

#[test]
fn local_ground_on_simulated_rough_and_sloped_terrain() {
    let scenes: Vec<SimScene> = standard_sim_scenes().iter().map(sim_scene).collect();
    let default = totals(&scenes, GroundMethod::Local, &LocalGroundParams::default());
    let low = totals(
        &scenes,
        GroundMethod::Local,
        &LocalGroundParams::keep_low_obstacles(),
    );
    let ransac = totals(&scenes, GroundMethod::Ransac, &LocalGroundParams::default());
    eprintln!("default {default:?}\nkeep_low_obstacles {low:?}\nransac {ransac:?}");
    assert!(
        default.seen >= 200,
        "too few visible obstacles: {}",
        default.seen
    );
    // The targets, met by the low-obstacle profile over the nine scenes.
    let share = low.kept as f64 / low.seen as f64;
    assert!(share >= 0.95, "obstacles kept {share}");
    assert!(
        low.precision >= 0.98,
        "mean ground precision {}",
        low.precision
    );
    // Both local profiles beat the single plane on every aggregate but ground recall.
    for t in [&default, &low] {
        assert!(t.kept > ransac.kept, "{t:?} vs {ransac:?}");
        assert!(t.precision > ransac.precision + 0.02);
        assert!(t.obstacle_recall > ransac.obstacle_recall + 0.15);
    }
    // The defaults trade some low obstacles for ground recall.
    assert!(default.ground_recall > low.ground_recall + 0.1);
    assert!(
        default.ground_recall >= 0.8,
        "ground recall {}",
        default.ground_recall
    );
}
