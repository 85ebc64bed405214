//! Criterion benches: every stage and the whole chain on one synthetic VLP-16 revolution
//! (~29 000 points: 16 lasers, 0.1° azimuth steps, rough 5° terrain, 40 obstacles).
//! Run on one core with `RAYON_NUM_THREADS=1`.
#![allow(clippy::unwrap_used)]
use criterion::{criterion_group, criterion_main, Criterion};
use lidarnav_core::PointCloud;
use lidarnav_filters::ground::{GroundMethod, GroundParams, GroundSegmenter};
use lidarnav_filters::scene::{generate, SceneParams};
use lidarnav_filters::{
    ChainConfig, ChainOutput, FilterChain, OutlierRemoval, SorParams, VoxelGrid, VoxelParams,
};

fn revolution() -> (Vec<[f32; 3]>, [f32; 3]) {
    let s = generate(&SceneParams {
        seed: 7,
        slope_deg: 5.0,
        azimuth_step_deg: 0.1,
        ..Default::default()
    });
    (s.points, s.origin)
}

fn bench(c: &mut Criterion) {
    let (pts, origin) = revolution();
    let cloud = PointCloud::from_xyz(pts.iter().copied());
    eprintln!("revolution: {} points", pts.len());
    let mut g = c.benchmark_group("revolution");
    g.sample_size(20);
    let mut vg = VoxelGrid::new(VoxelParams::cubic(0.05)).unwrap();
    let mut vout = Vec::new();
    g.bench_function("voxel_0.05", |b| {
        b.iter(|| vg.filter_positions(&pts, &mut vout))
    });
    let mut sor = OutlierRemoval::new(SorParams {
        parallel: false,
        ..SorParams::new(50, 0.55)
    })
    .unwrap();
    let mut kept = Vec::new();
    g.bench_function("sor_k50", |b| {
        b.iter(|| sor.filter_indices(&pts, &mut kept).unwrap())
    });
    for m in [GroundMethod::Local, GroundMethod::Ransac] {
        let mut gp = GroundParams {
            method: m,
            ..Default::default()
        };
        gp.local.origin = origin;
        let mut seg = GroundSegmenter::new(gp).unwrap();
        let mut lab = Vec::new();
        g.bench_function(format!("ground_{m:?}"), |b| {
            b.iter(|| seg.segment(&pts, &mut lab).unwrap())
        });
    }
    // The rover default (crop 0.5–40 m, 5 cm voxels, SOR k = 50 / 0.55, local ground) and the
    // autonomy loop's chain (`lidarnav_autonomy::experiment::loop_filters`: crop 0.5–30 m,
    // 10 cm voxels, SOR k = 10 / 1.0, local ground), both on one core.
    let mut loop_cfg = ChainConfig::default();
    if let Some(c) = loop_cfg.crop.as_mut() {
        c.max_range = 30.0;
    }
    loop_cfg.voxel = Some(VoxelParams::cubic(0.1));
    loop_cfg.outliers = Some(SorParams::new(10, 1.0));
    for (name, mut cfg) in [
        ("chain_default", ChainConfig::default()),
        ("chain_autonomy", loop_cfg),
    ] {
        if let Some(c) = cfg.crop.as_mut() {
            c.origin = origin;
        }
        if let Some(s) = cfg.outliers.as_mut() {
            s.parallel = false;
        }
        if let Some(gp) = cfg.ground.as_mut() {
            gp.local.origin = origin;
        }
        let mut chain = FilterChain::new(cfg).unwrap();
        let mut out = ChainOutput::default();
        let st = chain.run(&cloud, &mut out).unwrap();
        eprintln!("{name} stages: {:?}", st.stages);
        g.bench_function(name, |b| b.iter(|| chain.run(&cloud, &mut out).unwrap()));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
