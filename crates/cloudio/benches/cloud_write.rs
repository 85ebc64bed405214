//! Writing 1 M points as LAS, LAZ, PCD and PLY (to memory).
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lidarnav_cloudio::{CloudWriter, Fields, LasOptions, LasWriter, PcdWriter, PlyWriter};
use lidarnav_core::{CloudPoint, ReturnType};
use std::io::Cursor;

const N: usize = 1_000_000;

fn points() -> Vec<CloudPoint> {
    (0..N)
        .map(|i| {
            let a = i as f32 * 0.001;
            CloudPoint {
                x: 10.0 * a.cos() + (i % 7) as f32 * 0.01,
                y: 10.0 * a.sin(),
                z: (i % 16) as f32 * 0.1,
                intensity: (i % 256) as u8,
                ring: (i % 16) as u8,
                return_type: ReturnType::Strongest,
                time: 1.5e8 + i as f64 * 1e-6,
            }
        })
        .collect()
}

fn run(w: &mut dyn CloudWriter, p: &[CloudPoint]) {
    for c in p.chunks(10_000) {
        w.write_points(c).unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
}

fn bench(c: &mut Criterion) {
    let p = points();
    let mut g = c.benchmark_group("write_1M_points");
    g.throughput(Throughput::Elements(N as u64));
    g.sample_size(10);
    let buf = || Cursor::new(Vec::with_capacity(40 << 20));
    g.bench_function("las", |b| {
        b.iter(|| {
            run(
                &mut LasWriter::new(buf(), Fields::ALL, LasOptions::default(), false)
                    .unwrap_or_else(|e| panic!("{e}")),
                &p,
            )
        })
    });
    g.bench_function("laz", |b| {
        b.iter(|| {
            run(
                &mut LasWriter::new(buf(), Fields::ALL, LasOptions::default(), true)
                    .unwrap_or_else(|e| panic!("{e}")),
                &p,
            )
        })
    });
    g.bench_function("pcd_binary", |b| {
        b.iter(|| {
            run(
                &mut PcdWriter::new(buf(), Fields::ALL).unwrap_or_else(|e| panic!("{e}")),
                &p,
            )
        })
    });
    g.bench_function("ply_binary", |b| {
        b.iter(|| {
            run(
                &mut PlyWriter::new(buf(), Fields::ALL, false).unwrap_or_else(|e| panic!("{e}")),
                &p,
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
