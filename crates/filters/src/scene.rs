//! Labelled synthetic VLP-16 scenes over rough and sloped terrain, and the scores of a ground
//! segmentation against their labels.
//!
//! A scene is a single VLP-16-like revolution (16 lasers from −15° to +15° every 2°, one
//! firing every 0.2° of azimuth: 28 800 rays) from a sensor `sensor_height` above terrain
//! `z = tan(slope)·(x cos a + y sin a) + bumps(x, y)`, where the bumps are a sum of four
//! sinusoids 2–8 m long whose amplitudes add up to `roughness` (so the ground spreads over
//! ±`roughness`), on which stand yawed boxes 10 cm to 2 m tall. Every return carries its label:
//! 0 for ground, `k + 1` for obstacle k. Ranges get uniform noise of ±`range_noise`.
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Scene parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneParams {
    pub seed: u64,
    /// Terrain slope in degrees and the direction it rises towards (radians from +x).
    pub slope_deg: f32,
    pub slope_dir: f32,
    /// Peak deviation of the terrain from its mean plane, metres.
    pub roughness: f32,
    pub sensor_height: f32,
    pub obstacles: usize,
    pub min_height: f32,
    pub max_height: f32,
    /// Obstacles stand between these ranges from the sensor.
    pub obstacle_range: (f32, f32),
    pub max_range: f32,
    pub range_noise: f32,
    /// Azimuth step in degrees (0.2 for a VLP-16 at 10 Hz).
    pub azimuth_step_deg: f32,
}

impl Default for SceneParams {
    fn default() -> Self {
        SceneParams {
            seed: 1,
            slope_deg: 0.0,
            slope_dir: 0.0,
            roughness: 0.1,
            sensor_height: 0.8,
            obstacles: 40,
            min_height: 0.1,
            max_height: 2.0,
            obstacle_range: (3.5, 22.0),
            max_range: 100.0,
            range_noise: 0.01,
            azimuth_step_deg: 0.2,
        }
    }
}

/// A box standing on the terrain.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    pub center: [f32; 2],
    /// Half extents along its own x and y.
    pub half: [f32; 2],
    pub yaw: f32,
    /// Bottom (sunk slightly into the terrain) and top z.
    pub z_min: f32,
    pub z_max: f32,
    /// Height above the terrain at its centre.
    pub height: f32,
}

/// A labelled revolution.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    pub points: Vec<[f32; 3]>,
    /// 0 = ground, k + 1 = `obstacles[k]`.
    pub labels: Vec<u32>,
    /// Height of each return above the terrain directly below it, metres.
    pub heights: Vec<f32>,
    pub obstacles: Vec<Obstacle>,
    /// Sensor position.
    pub origin: [f32; 3],
}

struct Terrain {
    tan_slope: f32,
    dir: [f32; 2],
    waves: Vec<([f32; 2], f32, f32)>,
}

impl Terrain {
    fn z(&self, x: f32, y: f32) -> f32 {
        let mut z = self.tan_slope * (x * self.dir[0] + y * self.dir[1]);
        for (k, ph, a) in &self.waves {
            z += a * (k[0] * x + k[1] * y + ph).sin();
        }
        z
    }
}

/// Generates a scene.
pub fn generate(p: &SceneParams) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let weights = [0.4f32, 0.3, 0.2, 0.1];
    let waves = weights
        .iter()
        .map(|w| {
            let len: f32 = rng.gen_range(2.0..8.0);
            let th: f32 = rng.gen_range(0.0..std::f32::consts::TAU);
            let k = std::f32::consts::TAU / len;
            (
                [k * th.cos(), k * th.sin()],
                rng.gen_range(0.0..std::f32::consts::TAU),
                w * p.roughness,
            )
        })
        .collect();
    let terrain = Terrain {
        tan_slope: p.slope_deg.to_radians().tan(),
        dir: [p.slope_dir.cos(), p.slope_dir.sin()],
        waves,
    };
    let origin = [0.0, 0.0, terrain.z(0.0, 0.0) + p.sensor_height];
    let mut obstacles: Vec<Obstacle> = Vec::new();
    let mut tries = 0;
    while obstacles.len() < p.obstacles && tries < p.obstacles * 100 {
        tries += 1;
        // Heights log-uniform, so low obstacles are as common as tall ones.
        let h = (rng.gen_range(p.min_height.ln()..=p.max_height.ln())).exp();
        let hx = rng.gen_range(0.08..0.2f32.max(0.5 * h.min(1.2)));
        let hy = rng.gen_range(0.08..0.2f32.max(0.5 * h.min(1.2)));
        let r = rng.gen_range(p.obstacle_range.0..p.obstacle_range.1);
        let az: f32 = rng.gen_range(0.0..std::f32::consts::TAU);
        let c = [r * az.cos(), r * az.sin()];
        let reach = (hx * hx + hy * hy).sqrt();
        if obstacles.iter().any(|o| {
            let d = ((o.center[0] - c[0]).powi(2) + (o.center[1] - c[1]).powi(2)).sqrt();
            d < reach + (o.half[0].powi(2) + o.half[1].powi(2)).sqrt() + 0.5
        }) {
            continue;
        }
        let yaw = rng.gen_range(0.0..std::f32::consts::PI);
        let mut zmin = f32::INFINITY;
        for (sx, sy) in [
            (-1.0, -1.0),
            (1.0, -1.0),
            (-1.0, 1.0),
            (1.0, 1.0),
            (0.0, 0.0),
        ] {
            let (s, co) = yaw.sin_cos();
            let x = c[0] + co * sx * hx - s * sy * hy;
            let y = c[1] + s * sx * hx + co * sy * hy;
            zmin = zmin.min(terrain.z(x, y));
        }
        let zc = terrain.z(c[0], c[1]);
        obstacles.push(Obstacle {
            center: c,
            half: [hx, hy],
            yaw,
            z_min: zmin - 0.05,
            z_max: zc + h,
            height: h,
        });
    }
    let mut points = Vec::new();
    let mut labels = Vec::new();
    let mut heights = Vec::new();
    let n_az = (360.0 / p.azimuth_step_deg).round() as usize;
    for ai in 0..n_az {
        let az = (ai as f32 * p.azimuth_step_deg).to_radians();
        for laser in 0..16 {
            let el = (-15.0 + 2.0 * laser as f32).to_radians();
            let d = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
            let mut best = (p.max_range, u32::MAX);
            for (k, o) in obstacles.iter().enumerate() {
                if let Some(t) = ray_box(origin, d, o) {
                    if t < best.0 {
                        best = (t, k as u32 + 1);
                    }
                }
            }
            if let Some(t) = ray_terrain(origin, d, &terrain, best.0) {
                if t < best.0 {
                    best = (t, 0);
                }
            }
            if best.1 == u32::MAX {
                continue;
            }
            let t = best.0 + rng.gen_range(-p.range_noise..=p.range_noise);
            let q = [
                origin[0] + t * d[0],
                origin[1] + t * d[1],
                origin[2] + t * d[2],
            ];
            heights.push(q[2] - terrain.z(q[0], q[1]));
            points.push(q);
            labels.push(best.1);
        }
    }
    Scene {
        points,
        labels,
        heights,
        obstacles,
        origin,
    }
}

fn ray_box(o: [f32; 3], d: [f32; 3], b: &Obstacle) -> Option<f32> {
    let (s, c) = b.yaw.sin_cos();
    // Into the box frame (rotate by −yaw about z, centre at the origin).
    let rx = o[0] - b.center[0];
    let ry = o[1] - b.center[1];
    let lo = [c * rx + s * ry, -s * rx + c * ry, o[2]];
    let ld = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
    let mins = [-b.half[0], -b.half[1], b.z_min];
    let maxs = [b.half[0], b.half[1], b.z_max];
    let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
    for a in 0..3 {
        if ld[a].abs() < 1e-9 {
            if lo[a] < mins[a] || lo[a] > maxs[a] {
                return None;
            }
        } else {
            let ta = (mins[a] - lo[a]) / ld[a];
            let tb = (maxs[a] - lo[a]) / ld[a];
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}

fn ray_terrain(o: [f32; 3], d: [f32; 3], ter: &Terrain, t_max: f32) -> Option<f32> {
    let gap = |t: f32| o[2] + t * d[2] - ter.z(o[0] + t * d[0], o[1] + t * d[1]);
    let mut t = 0.0f32;
    let mut g = gap(t);
    while t < t_max {
        let step = (0.5 * g).max(0.01);
        let tn = t + step;
        let gn = gap(tn);
        if gn <= 0.0 {
            let (mut a, mut b) = (t, tn);
            for _ in 0..30 {
                let m = 0.5 * (a + b);
                if gap(m) > 0.0 {
                    a = m;
                } else {
                    b = m;
                }
            }
            return Some(0.5 * (a + b));
        }
        t = tn;
        g = gn;
    }
    None
}

/// Scores of a ground segmentation against the labels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GroundScore {
    pub points: usize,
    pub ground_points: usize,
    pub obstacle_points: usize,
    /// Share of obstacle points labelled non-ground.
    pub obstacle_recall: f64,
    /// Share of the points labelled ground that are ground.
    pub ground_precision: f64,
    /// Share of ground points labelled ground.
    pub ground_recall: f64,
    /// Obstacles of at least `min_obstacle_height` with at least one return higher than
    /// `visible_height` above the terrain (a box whose returns all lie in the lowest few
    /// centimetres of its face is indistinguishable from ground for any geometric method).
    pub obstacles_seen: usize,
    /// Of those, the ones with at least `min(2, returns)` returns labelled non-ground.
    pub obstacles_kept: usize,
    pub obstacles_kept_share: f64,
}

/// Scores `is_ground` against `scene`'s labels; obstacles lower than `min_obstacle_height` are
/// left out of the obstacle counts (their points still count as obstacle points).
pub fn score(
    scene: &Scene,
    is_ground: &[bool],
    min_obstacle_height: f32,
    visible_height: f32,
) -> GroundScore {
    let mut s = GroundScore {
        points: scene.points.len(),
        ..Default::default()
    };
    let mut hits = vec![0usize; scene.obstacles.len()];
    let mut kept = vec![0usize; scene.obstacles.len()];
    let mut visible = vec![false; scene.obstacles.len()];
    let (mut tp_obs, mut pred_ground, mut true_ground_pred) = (0usize, 0usize, 0usize);
    for (i, (&l, &g)) in scene.labels.iter().zip(is_ground).enumerate() {
        if g {
            pred_ground += 1;
        }
        if l == 0 {
            s.ground_points += 1;
            if g {
                true_ground_pred += 1;
            }
        } else {
            s.obstacle_points += 1;
            let k = (l - 1) as usize;
            hits[k] += 1;
            if scene.heights.get(i).is_some_and(|&h| h >= visible_height) {
                visible[k] = true;
            }
            if !g {
                tp_obs += 1;
                kept[k] += 1;
            }
        }
    }
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    s.obstacle_recall = ratio(tp_obs, s.obstacle_points);
    s.ground_precision = ratio(true_ground_pred, pred_ground);
    s.ground_recall = ratio(true_ground_pred, s.ground_points);
    for (k, o) in scene.obstacles.iter().enumerate() {
        if o.height >= min_obstacle_height && visible[k] {
            s.obstacles_seen += 1;
            if kept[k] >= hits[k].min(2) {
                s.obstacles_kept += 1;
            }
        }
    }
    s.obstacles_kept_share = ratio(s.obstacles_kept, s.obstacles_seen);
    s
}
