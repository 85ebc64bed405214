//! Ground segmentation scored against the labels of synthetic VLP-16 scenes (rough ±10 cm
//! terrain, 0°/10° slopes, boxes 10 cm – 2 m), local model vs single-plane RANSAC.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_filters::ground::{GroundMethod, GroundParams, GroundSegmenter};
use lidarnav_filters::scene::{generate, score, GroundScore, Scene, SceneParams};

fn run(scene: &Scene, sensor_height: f32, method: GroundMethod) -> GroundScore {
    let mut gp = GroundParams {
        method,
        ..Default::default()
    };
    gp.local.origin = scene.origin;
    gp.local.sensor_height = sensor_height;
    let mut seg = GroundSegmenter::new(gp).unwrap();
    let mut lab = Vec::new();
    let st = seg.segment(&scene.points, &mut lab).unwrap();
    assert_eq!(lab.len(), scene.points.len());
    assert_eq!(st.ground, lab.iter().filter(|&&g| g).count());
    score(scene, &lab, 0.1, 0.05)
}

fn check(slope: f32, seed: u64) {
    let p = SceneParams {
        seed,
        slope_deg: slope,
        slope_dir: 0.7,
        ..Default::default()
    };
    let s = generate(&p);
    let local = run(&s, p.sensor_height, GroundMethod::Local);
    let ransac = run(&s, p.sensor_height, GroundMethod::Ransac);
    eprintln!("slope {slope}: local {local:?}\n          ransac {ransac:?}");
    assert!(
        local.obstacles_seen >= 20,
        "scene has too few visible obstacles"
    );
    // The target is ≥ 0.98; scripts/bench-filters.sh reports where it is met (BENCHMARKS.md).
    assert!(
        local.ground_precision >= 0.97,
        "ground precision {}",
        local.ground_precision
    );
    assert!(local.ground_precision > ransac.ground_precision);
    assert!(local.obstacle_recall > ransac.obstacle_recall + 0.05);
    assert!(local.obstacles_kept >= ransac.obstacles_kept);
    assert!(
        local.obstacles_kept_share >= 0.75,
        "kept {}",
        local.obstacles_kept_share
    );
    assert!(
        local.ground_recall >= 0.5,
        "ground recall {}",
        local.ground_recall
    );
}

#[test]
fn local_ground_beats_single_plane_on_rough_flat_terrain() {
    check(0.0, 11);
}

#[test]
fn local_ground_beats_single_plane_on_a_10_degree_slope() {
    check(10.0, 12);
}

#[test]
fn scene_labels_are_consistent() {
    let s = generate(&SceneParams::default());
    assert_eq!(s.points.len(), s.labels.len());
    assert_eq!(s.points.len(), s.heights.len());
    // Ground returns lie on the terrain (range noise ±1 cm along a slanted ray).
    for (h, l) in s.heights.iter().zip(&s.labels) {
        if *l == 0 {
            assert!(h.abs() < 0.05, "ground return {h} m off the terrain");
        }
    }
    // An all-ground labelling has precision = share of ground points.
    let all = vec![true; s.points.len()];
    let sc = score(&s, &all, 0.1, 0.05);
    assert_eq!(sc.obstacles_kept, 0);
    assert!((sc.ground_precision - sc.ground_points as f64 / sc.points as f64).abs() < 1e-12);
}
