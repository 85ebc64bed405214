//! Throughput of the MIP parser on the real stream, repeated in memory to a few MB and pushed
//! in 4 KiB reads like a serial port delivers them.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lidarnav_mip::{Framer, ImuSample, MipParser};
use std::hint::black_box;

const BIN: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../test-data/mip/mip_data.bin"
);

fn bench(c: &mut Criterion) {
    let data = std::fs::read(BIN).unwrap_or_default().repeat(10);
    let mut g = c.benchmark_group("mip");
    g.throughput(Throughput::Bytes(data.len() as u64));
    g.bench_function("parse/mip_data.bin", |b| {
        b.iter(|| {
            let mut p = MipParser::new();
            let mut n = 0usize;
            for c in data.chunks(4096) {
                p.push(c);
                while let Some(m) = p.next_packet() {
                    n += black_box(&m).descriptor_set as usize;
                }
            }
            p.finish();
            while p.next_packet().is_some() {}
            n
        })
    });
    g.bench_function("frame/mip_data.bin", |b| {
        b.iter(|| {
            let mut f = Framer::new();
            let mut n = 0usize;
            for c in data.chunks(4096) {
                f.push(c);
                while let Some(p) = f.next_packet() {
                    n += black_box(p.payload.len());
                }
            }
            n
        })
    });
    g.finish();
    let s = ImuSample {
        reference_time_ns: Some(1),
        reference_time_delta_ns: Some(8_000_000),
        accel_g: Some([0.0, 0.0, -1.0]),
        gyro_rad_s: Some([0.01, 0.02, 0.03]),
        ..Default::default()
    };
    c.bench_function("mip/encode_imu", |b| b.iter(|| black_box(&s).encode()));
}

criterion_group!(benches, bench);
criterion_main!(benches);
