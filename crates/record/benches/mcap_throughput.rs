//! MCAP write and read throughput of raw VLP-16-sized messages (MB/s of payload).
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lidarnav_core::HostTime;
use lidarnav_record::{Compression, McapReader, RecordWriter, Stream, WriterOptions};
use std::io::Cursor;

const N: usize = 4000;

fn payloads() -> Vec<Vec<u8>> {
    // VLP-16-like packets: a repeating block structure with varying ranges, like real data
    (0..N)
        .map(|i| {
            (0..1206)
                .map(|k| ((k % 100) as u8).wrapping_mul(3) ^ ((i + k / 3) % 251) as u8)
                .collect()
        })
        .collect()
}

fn write(p: &[Vec<u8>], opts: WriterOptions) -> Vec<u8> {
    let mut w = RecordWriter::new(Cursor::new(Vec::with_capacity(6 << 20)), opts)
        .unwrap_or_else(|e| panic!("{e}"));
    for (i, d) in p.iter().enumerate() {
        w.write_raw(
            &Stream::VlpData,
            HostTime(1_700_000_000_000_000_000 + i as i64 * 1_327_000),
            d,
        )
        .unwrap_or_else(|e| panic!("{e}"));
    }
    w.into_inner()
        .unwrap_or_else(|e| panic!("{e}"))
        .into_inner()
}

fn bench(c: &mut Criterion) {
    let p = payloads();
    let bytes = (N * 1206) as u64;
    let mut g = c.benchmark_group("mcap");
    g.throughput(Throughput::Bytes(bytes));
    g.sample_size(10);
    for (name, comp) in [
        ("zstd", Some(Compression::Zstd)),
        ("lz4", Some(Compression::Lz4)),
        ("none", None),
    ] {
        let opts = WriterOptions {
            compression: comp,
            ..Default::default()
        };
        g.bench_function(format!("write_{name}"), |b| {
            b.iter(|| write(&p, opts.clone()))
        });
        let file = write(&p, opts.clone());
        g.bench_function(format!("read_{name}"), |b| {
            b.iter(|| {
                let r = McapReader::new(Cursor::new(&file[..])).unwrap_or_else(|e| panic!("{e}"));
                r.map(|m| m.map(|m| m.data.len()).unwrap_or(0))
                    .sum::<usize>()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
