use lidarnav_filters::ground::{GroundParams, GroundSegmenter};
use lidarnav_filters::scene::{generate, SceneParams};
fn main() {
    let slope: f32 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.0);
    for seed in 1..=3u64 {
        let sp = SceneParams {
            seed,
            slope_deg: slope,
            slope_dir: seed as f32 * 1.3,
            ..Default::default()
        };
        let s = generate(&sp);
        let mut gp = GroundParams::default();
        gp.local.origin = s.origin;
        gp.local.sensor_height = sp.sensor_height;
        let mut seg = GroundSegmenter::new(gp).unwrap();
        let mut lab = Vec::new();
        let st = seg.segment(&s.points, &mut lab).unwrap();
        println!("seed {seed} {st:?}");
        for (k, o) in s.obstacles.iter().enumerate() {
            let idx: Vec<usize> = (0..s.labels.len())
                .filter(|&i| s.labels[i] == k as u32 + 1)
                .collect();
            let kept = idx.iter().filter(|&&i| !lab[i]).count();
            if !idx.is_empty() && kept < 2.min(idx.len()) {
                let r = (o.center[0].powi(2) + o.center[1].powi(2)).sqrt();
                let hs: Vec<String> = idx
                    .iter()
                    .map(|&i| format!("{:.2}", s.points[i][2] - o.z_min - 0.05))
                    .collect();
                println!(
                    "  lost h={:.2} r={:.1} hits={} kept={} heights {}",
                    o.height,
                    r,
                    idx.len(),
                    kept,
                    hs.join(" ")
                );
            }
        }
        let gt_ground_lost = (0..s.labels.len()).filter(|&i| s.labels[i] == 0 && !lab[i]);
        let mut hist = [0usize; 10];
        for i in gt_ground_lost {
            let p = s.points[i];
            let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
            hist[((r / 5.0) as usize).min(9)] += 1;
        }
        println!("  ground-as-obstacle by 5 m range: {hist:?}");
    }
}
