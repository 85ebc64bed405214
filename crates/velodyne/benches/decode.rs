//! Decoding the real MRPT VLP-16 capture's data packets into points (one core).
//! `cargo bench -p lidarnav-velodyne --bench decode`
#![allow(clippy::unwrap_used, clippy::expect_used)]
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use flate2::read::GzDecoder;
use lidarnav_velodyne::{Decoder, DecoderConfig, PcapReader, RevolutionAssembler};
use std::io::Read;

fn payloads() -> Vec<Vec<u8>> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../test-data/velodyne/sample_velodyne_vlp16_gps.pcap.gz"
    );
    let mut bytes = Vec::new();
    GzDecoder::new(std::fs::File::open(path).unwrap())
        .read_to_end(&mut bytes)
        .unwrap();
    PcapReader::new(&bytes[..])
        .unwrap()
        .velodyne_only()
        .map(|d| d.unwrap())
        .filter(|d| d.is_data_packet())
        .map(|d| d.payload)
        .collect()
}

fn bench(c: &mut Criterion) {
    let pkts = payloads();
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut out = Vec::with_capacity(400 * pkts.len());
    let points: usize = pkts
        .iter()
        .map(|p| dec.decode(p, 0.0, &mut out).unwrap().points)
        .sum();
    let mut g = c.benchmark_group("velodyne");
    g.throughput(Throughput::Elements(points as u64));
    g.bench_function("decode_mrpt_pcap_points", |b| {
        b.iter(|| {
            out.clear();
            for p in &pkts {
                dec.decode(std::hint::black_box(p), 0.0, &mut out).unwrap();
            }
            std::hint::black_box(out.len())
        })
    });
    g.bench_function("assemble_mrpt_pcap_revolutions", |b| {
        b.iter(|| {
            let mut asm = RevolutionAssembler::new(Decoder::new(DecoderConfig::default()), 0.0);
            let mut n = 0;
            for p in &pkts {
                if let (Some(r), _) = asm.push(p, 0.0).unwrap() {
                    n += r.points.len();
                }
            }
            std::hint::black_box(n)
        })
    });
    g.finish();
    let mut bytes = Vec::new();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../test-data/velodyne/sample_velodyne_vlp16_gps.pcap.gz"
    );
    GzDecoder::new(std::fs::File::open(path).unwrap())
        .read_to_end(&mut bytes)
        .unwrap();
    let mut g = c.benchmark_group("velodyne_pcap");
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function("read_mrpt_pcap_datagrams", |b| {
        b.iter(|| {
            PcapReader::new(&bytes[..])
                .unwrap()
                .filter_map(Result::ok)
                .count()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
