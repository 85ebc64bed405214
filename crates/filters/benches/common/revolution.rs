//! The benchmark revolution and chain configurations shared by `benches/filters.rs` and
//! `examples/chain_cpu.rs` (included by `#[path]`).
use lidarnav_filters::scene::{generate, SceneParams};
use lidarnav_filters::{ChainConfig, SorParams, VoxelParams};

/// One synthetic VLP-16 revolution (~29 000 points: 16 lasers, 0.1° azimuth steps, rough 5°
/// terrain, 40 obstacles) and its sensor origin.
pub fn revolution() -> (Vec<[f32; 3]>, [f32; 3]) {
    let s = generate(&SceneParams {
        seed: 7,
        slope_deg: 5.0,
        azimuth_step_deg: 0.1,
        ..Default::default()
    });
    (s.points, s.origin)
}

/// The rover default (crop 0.5–40 m, 5 cm voxels, SOR k = 50 / 0.55, local ground) and the
/// autonomy loop's chain (`lidarnav_autonomy::loop_filters`: crop 0.5–30 m, 10 cm
/// voxels, SOR k = 10 / 1.0, local ground), centred on `origin`, single-threaded.
pub fn chains(origin: [f32; 3]) -> [(&'static str, ChainConfig); 2] {
    let mut loop_cfg = ChainConfig::default();
    if let Some(c) = loop_cfg.crop.as_mut() {
        c.max_range = 30.0;
    }
    loop_cfg.voxel = Some(VoxelParams::cubic(0.1));
    loop_cfg.outliers = Some(SorParams::new(10, 1.0));
    let mut out = [
        ("chain_default", ChainConfig::default()),
        ("chain_autonomy", loop_cfg),
    ];
    for (_, cfg) in out.iter_mut() {
        if let Some(c) = cfg.crop.as_mut() {
            c.origin = origin;
        }
        if let Some(s) = cfg.outliers.as_mut() {
            s.parallel = false;
        }
        if let Some(gp) = cfg.ground.as_mut() {
            gp.local.origin = origin;
        }
    }
    out
}
