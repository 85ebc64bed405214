//! Criterion benches: every stage and the whole chain on one synthetic VLP-16 revolution
//! (~29 000 points: 16 lasers, 0.1° azimuth steps, rough 5° terrain, 40 obstacles).
//! Run on one core with `RAYON_NUM_THREADS=1`.
#![allow(clippy::unwrap_used)]
use criterion::{criterion_group, criterion_main, Criterion};
use lidarnav_core::PointCloud;
use lidarnav_filters::ground::{GroundMethod, GroundParams, GroundSegmenter};
use lidarnav_filters::{
    ChainOutput, FilterChain, OutlierRemoval, SorParams, VoxelGrid, VoxelParams,
};

#[path = "common/revolution.rs"]
mod revolution;
use revolution::{chains, revolution};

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
    // The rover default and the autonomy loop's chain, both on one core.
    for (name, cfg) in chains(origin) {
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
