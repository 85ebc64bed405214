//! Throughput of the SBP parser on the real logs, repeated in memory to a few MB and pushed
//! in 4 KiB reads like a serial port delivers them.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lidarnav_sbp::{Framer, SbpParser};
use std::hint::black_box;

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/sbp/");

fn input(name: &str, reps: usize) -> Vec<u8> {
    let one = std::fs::read(format!("{DIR}{name}")).unwrap_or_default();
    one.repeat(reps)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("sbp");
    for (name, reps) in [("roundtrip.sbp", 20), ("piksi_v2_20150423-154336.sbp", 80)] {
        let data = input(name, reps);
        g.throughput(Throughput::Bytes(data.len() as u64));
        g.bench_function(format!("parse/{name}"), |b| {
            b.iter(|| {
                let mut p = SbpParser::new();
                let mut n = 0usize;
                for c in data.chunks(4096) {
                    p.push(c);
                    while let Some(m) = p.next_message() {
                        n += black_box(&m).sender as usize & 1;
                    }
                }
                p.finish();
                while p.next_message().is_some() {}
                n
            })
        });
        g.bench_function(format!("frame/{name}"), |b| {
            b.iter(|| {
                let mut f = Framer::new();
                let mut n = 0usize;
                for c in data.chunks(4096) {
                    f.push(c);
                    while let Some(fr) = f.next_frame() {
                        n += black_box(fr.payload.len());
                    }
                }
                n
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
