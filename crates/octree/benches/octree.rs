//! Criterion benches: scan insertion (scan_dat at 0.2 / 0.1 / 0.05 m, 1 and 2 threads),
//! one VLP-16 revolution at 0.1 m, ray keys, queries, .bt/.ot I/O.
//! Short run: `cargo bench -p lidarnav-octree -- --warm-up-time 1 --measurement-time 3`
#![allow(clippy::unwrap_used, clippy::expect_used)]
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use lidarnav_octree::{vlp16, InsertOptions, OcTree, OccupancyParams, ScanGraph};
use std::io::Read;

fn scan_dat() -> (Vec<[f32; 3]>, [f32; 3]) {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../test-data/octomap/scan_dat.graph.gz"
    );
    let mut raw = Vec::new();
    flate2::read::GzDecoder::new(std::fs::File::open(p).unwrap())
        .read_to_end(&mut raw)
        .unwrap();
    let g = ScanGraph::parse(&raw).unwrap();
    g.nodes[0].to_world()
}

fn params() -> OccupancyParams {
    OccupancyParams::from_probabilities(0.63, 0.4, 0.12, 0.97, 0.5)
}

fn insertion(c: &mut Criterion) {
    let (pts, origin) = scan_dat();
    let mut g = c.benchmark_group("insert_scan_dat");
    g.sample_size(10);
    g.throughput(Throughput::Elements(pts.len() as u64));
    for res in [0.2, 0.1, 0.05] {
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            g.bench_with_input(
                BenchmarkId::new(format!("res{res}"), format!("threads{threads}")),
                &res,
                |b, &res| {
                    b.iter(|| {
                        let mut t = OcTree::with_params(res, params()).unwrap();
                        pool.install(|| {
                            t.insert_point_cloud_with(
                                &pts,
                                origin,
                                InsertOptions {
                                    max_range: 60.0,
                                    lazy: false,
                                    discretize: false,
                                    threads,
                                },
                            )
                        });
                        t.size()
                    })
                },
            );
        }
    }
    g.finish();
}

fn vlp16_revolution(c: &mut Criterion) {
    let revs: Vec<_> = (0..10).map(vlp16::revolution).collect();
    let mut g = c.benchmark_group("vlp16_r0.1");
    g.sample_size(10);
    let n: usize = revs.iter().map(|r| r.points.len()).sum();
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("10_revolutions_1s_of_data", |b| {
        b.iter(|| {
            let mut t = OcTree::with_params(0.1, params()).unwrap();
            for r in &revs {
                t.insert_point_cloud(&r.points, r.origin, 60.0, false, false);
            }
            t.size()
        })
    });
    g.finish();
}

fn queries_and_io(c: &mut Criterion) {
    let (pts, origin) = scan_dat();
    let mut t = OcTree::with_params(0.1, params()).unwrap();
    t.insert_point_cloud(&pts, origin, 60.0, false, false);
    let km = *t.key_map();
    c.bench_function("ray_keys_scan_dat_r0.1", |b| {
        let mut out = Vec::new();
        b.iter(|| {
            let mut n = 0;
            for p in pts.iter().step_by(10) {
                lidarnav_octree::ray_keys(&km, origin, *p, &mut out);
                n += out.len();
            }
            n
        })
    });
    c.bench_function("search_8820_points", |b| {
        b.iter(|| {
            pts.iter()
                .step_by(10)
                .filter(|p| t.is_occupied_at(**p) == Some(true))
                .count()
        })
    });
    c.bench_function("write_ot_r0.1", |b| {
        b.iter(|| {
            let mut v = Vec::new();
            t.write_ot(&mut v).unwrap();
            v.len()
        })
    });
    let mut ot = Vec::new();
    t.write_ot(&mut ot).unwrap();
    c.bench_function("read_ot_r0.1", |b| {
        b.iter(|| OcTree::parse_ot(&ot, params()).unwrap().size())
    });
}

criterion_group!(benches, insertion, vlp16_revolution, queries_and_io);
criterion_main!(benches);
