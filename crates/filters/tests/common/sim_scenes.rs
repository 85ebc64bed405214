//! Labelled VLP-16 revolutions from the simulator (`lidarnav-sim`): the rover stands still on
//! rough (±`roughness`) and sloped terrain among yawed boxes 10 cm – 2 m tall; one revolution
//! (10 Hz, strongest return, the simulator's default range noise σ = 3 cm) is collected with
//! the simulator's per-return object ids as ground truth (0 = ground, i + 1 = `objects[i]`).
//! Points are in the level ENU frame (as after georeferencing), so a slope is a slope.
//!
//! Shared by `tests/sim_ground.rs` and `examples/ground_scenes.rs` (via `#[path]`).
#![allow(dead_code)]
use lidarnav_filters::scene::{Obstacle, Scene};
use lidarnav_sim::scenario::{Object, Shape};
use lidarnav_sim::{builtin, DriveCommand, Sim, SimOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One simulator scene.
#[derive(Clone, Debug)]
pub struct SimSceneSpec {
    pub name: String,
    pub seed: u64,
    /// Slope of the terrain plane, degrees, rising towards `slope_dir` (radians from +x).
    pub slope_deg: f64,
    pub slope_dir: f64,
    /// Relief amplitude (±m) and wavelength (m) of the simulator's value-noise terrain.
    pub roughness: f64,
    pub wavelength: f64,
    pub obstacles: usize,
    /// Box heights are log-uniform in this range, m.
    pub height_range: (f64, f64),
    /// Boxes stand at these distances from the rover, m.
    pub obstacle_range: (f64, f64),
}

impl SimSceneSpec {
    pub fn new(name: &str, seed: u64, slope_deg: f64) -> Self {
        SimSceneSpec {
            name: name.to_string(),
            seed,
            slope_deg,
            slope_dir: seed as f64 * 1.3,
            roughness: 0.1,
            wavelength: 1.5,
            obstacles: 36,
            height_range: (0.1, 2.0),
            obstacle_range: (3.0, 20.0),
        }
    }
}

/// A simulated, labelled revolution and the sensor height above the terrain below it.
pub struct SimScene {
    pub scene: Scene,
    pub sensor_height: f32,
}

/// Runs the simulator for one revolution and converts its labelled returns.
pub fn sim_scene(spec: &SimSceneSpec) -> SimScene {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0x5eed_9a0d);
    let mut sc = builtin::builtin("square", spec.seed).expect("built-in scenario");
    sc.name = spec.name.clone();
    sc.area.min = [-40.0, -40.0];
    sc.area.max = [40.0, 40.0];
    let g = spec.slope_deg.to_radians().tan();
    sc.terrain.slope = [g * spec.slope_dir.cos(), g * spec.slope_dir.sin()];
    sc.terrain.roughness = spec.roughness;
    sc.terrain.roughness_wavelength = spec.wavelength;
    sc.terrain.seed = spec.seed;
    sc.terrain.bumps.clear();
    sc.terrain.kerbs.clear();
    sc.movers.clear();
    sc.mission.start = [0.0, 0.0, rng.gen_range(0.0..360.0)];
    sc.mission.waypoints.clear();
    let mut objects: Vec<Object> = Vec::new();
    let mut placed: Vec<([f64; 2], f64)> = Vec::new();
    let (hl, hh) = (spec.height_range.0.ln(), spec.height_range.1.ln());
    let mut tries = 0;
    while objects.len() < spec.obstacles && tries < 10_000 {
        tries += 1;
        let r = rng.gen_range(spec.obstacle_range.0..spec.obstacle_range.1);
        let a = rng.gen_range(0.0..std::f64::consts::TAU);
        let c = [r * a.cos(), r * a.sin()];
        let size: [f64; 2] = [rng.gen_range(0.15..1.0), rng.gen_range(0.15..1.0)];
        let rad = 0.5 * (size[0] * size[0] + size[1] * size[1]).sqrt();
        if placed
            .iter()
            .any(|(p, q)| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt() < rad + q + 0.5)
        {
            continue;
        }
        let h = rng.gen_range(hl..hh).exp();
        placed.push((c, rad));
        objects.push(Object {
            name: format!("box{}", objects.len()),
            reflectivity: 40,
            shape: Shape::Box {
                center: c,
                size: [size[0], size[1], h],
                yaw_deg: rng.gen_range(0.0..180.0),
                bottom: 0.0,
            },
        });
    }
    sc.objects = objects;
    let mut sim = Sim::new(
        &sc,
        SimOptions {
            seed: spec.seed,
            collect_points: true,
            truth: false,
            ..Default::default()
        },
    )
    .expect("valid scenario");
    let rev_s = 1.0 / sc.sensors.lidar_rotation_hz;
    while sim.time() < rev_s - 1e-9 {
        sim.step(DriveCommand {
            steer_rad: 0.0,
            speed_mps: 0.0,
        })
        .expect("sim step");
    }
    let pts = sim.take_points();
    let pose = sim.true_pose();
    let l = sc.rover.mounts.lidar.xyz;
    let origin = pose.transform_point(lidarnav_core::DVec3::new(l[0], l[1], l[2]));
    let terrain = &sim.world().terrain;
    let mut scene = Scene {
        origin: [origin.x as f32, origin.y as f32, origin.z as f32],
        ..Default::default()
    };
    for p in &pts {
        scene
            .points
            .push([p.world.x as f32, p.world.y as f32, p.world.z as f32]);
        scene.labels.push(p.id as u32);
        scene
            .heights
            .push((p.world.z - terrain.height(p.world.x, p.world.y)) as f32);
    }
    for o in &sc.objects {
        if let Shape::Box {
            center,
            size,
            yaw_deg,
            ..
        } = o.shape
        {
            let z0 = terrain.height(center[0], center[1]);
            scene.obstacles.push(Obstacle {
                center: [center[0] as f32, center[1] as f32],
                half: [size[0] as f32 / 2.0, size[1] as f32 / 2.0],
                yaw: yaw_deg.to_radians() as f32,
                z_min: z0 as f32,
                z_max: (z0 + size[2]) as f32,
                height: size[2] as f32,
            });
        }
    }
    let sensor_height = (origin.z - terrain.height(origin.x, origin.y)) as f32;
    SimScene {
        scene,
        sensor_height,
    }
}

/// The benchmark scenes: rough flat ground and rough 5° and 10° slopes, three seeds each.
pub fn standard_sim_scenes() -> Vec<SimSceneSpec> {
    let mut v = Vec::new();
    for (tag, slope) in [
        ("sim_rough", 0.0),
        ("sim_slope5", 5.0),
        ("sim_slope10", 10.0),
    ] {
        for seed in 1..=3u64 {
            v.push(SimSceneSpec::new(&format!("{tag}_s{seed}"), seed, slope));
        }
    }
    v
}
