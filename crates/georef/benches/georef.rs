//! Georeferencing throughput: VLP-16 packets (decode included) with IMU and RTK records through
//! the streaming georeferencer, with and without writing LAS (to memory), and the streaming
//! cost of one second of a VLP-16 at its full point rate.
//!
//! The packets have a return on every channel (384 points per packet, 754 packets/s:
//! 289 536 points/s, the VLP-16's single-return maximum), so the figures are per real point.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use lidarnav_cloudio::{CloudWriter, Fields, LasOptions, LasWriter};
use lidarnav_core::{geodesy::enu_to_ned, DQuat, FixMode, HostTime};
use lidarnav_georef::{AttitudeSample, RtkPosition, RtkSample, Settings, WireGeoreferencer};
use lidarnav_velodyne::{encode_data_packet, EncodeBlock, ReturnMode, MODEL_VLP16};

enum In {
    Lidar(HostTime, Vec<u8>),
    Imu(HostTime, AttitudeSample),
    Rtk(HostTime, RtkSample),
}

const T0: f64 = 1_765_000_000.0;
const GPS: f64 = -315_964_800.0 + 18.0;

/// `secs` of a rover driving at 1.5 m/s while turning at 0.5 rad/s: 754 packets/s (384
/// points each), 100 Hz attitude, 10 Hz fixed RTK.
fn inputs(secs: f64) -> (Vec<In>, u64) {
    let mut v = Vec::new();
    let n_pkt = (secs * 754.0) as usize;
    for k in 0..n_pkt {
        let t = k as f64 * 1.327e-3;
        let blocks: [EncodeBlock; 12] = std::array::from_fn(|b| {
            EncodeBlock::uniform(
                ((t + b as f64 * 110.6e-6) * 3600.0) % 360.0,
                8.0 + b as f64,
                40,
            )
        });
        let toh = ((t + 1000.0) * 1e6) as u32;
        let bytes = encode_data_packet(&blocks, toh, ReturnMode::Strongest, MODEL_VLP16).unwrap();
        v.push(In::Lidar(
            HostTime::from_secs_f64(T0 + t + 0.0034),
            bytes.to_vec(),
        ));
    }
    for i in 0..(secs * 100.0) as usize {
        let t = i as f64 * 0.01;
        v.push(In::Imu(
            HostTime::from_secs_f64(T0 + t + 0.0015),
            AttitudeSample {
                gps_time_s: T0 + t + GPS,
                q_enu_imu: DQuat::from_rotation_z(0.5 * t),
            },
        ));
    }
    for i in 0..(secs * 10.0) as usize {
        let t = i as f64 * 0.1;
        let p = [1.5 * t, 0.0, 0.75];
        v.push(In::Rtk(
            HostTime::from_secs_f64(T0 + t + 0.05),
            RtkSample {
                gps_time_s: T0 + t + GPS,
                position: RtkPosition::BaselineNed(enu_to_ned(p)),
                fix: FixMode::FixedRtk,
            },
        ));
    }
    v.sort_by_key(|i| match i {
        In::Lidar(h, _) | In::Imu(h, _) | In::Rtk(h, _) => *h,
    });
    (v, n_pkt as u64 * 384)
}

fn settings() -> Settings {
    let mut s = Settings::default();
    s.georef.misalignment.heading_deg = Some(0.0);
    s.sync.window_s = 1.0;
    s
}

fn run(inputs: &[In], mut sink: impl FnMut(&mut Vec<lidarnav_core::CloudPoint>)) -> u64 {
    let mut g = WireGeoreferencer::new(&settings()).unwrap();
    let mut out = Vec::with_capacity(8192);
    let mut n = 0;
    for i in inputs {
        match i {
            In::Lidar(h, b) => g.push_lidar_packet(*h, b, &mut out),
            In::Imu(h, a) => g.core_mut().push_attitude(*h, a, &mut out),
            In::Rtk(h, r) => g.core_mut().push_rtk(*h, r, &mut out),
        }
        if out.len() >= 4096 {
            n += out.len() as u64;
            sink(&mut out);
            out.clear();
        }
    }
    g.finish(&mut out);
    n += out.len() as u64;
    sink(&mut out);
    n
}

fn bench(c: &mut Criterion) {
    let (inp, points) = inputs(4.0);
    // sanity: nearly every point comes out
    let n = run(&inp, |_| {});
    assert!(n as f64 > 0.95 * points as f64, "{n} of {points}");
    let mut g = c.benchmark_group("georef");
    g.throughput(Throughput::Elements(points));
    g.sample_size(10);
    g.bench_function("vlp16_packets_to_enu_points", |b| {
        b.iter(|| run(&inp, |_| {}))
    });
    g.bench_function("vlp16_packets_to_las_in_memory", |b| {
        b.iter(|| {
            let mut w = LasWriter::new(
                std::io::Cursor::new(Vec::with_capacity(64 << 20)),
                Fields::ALL,
                LasOptions::default(),
                false,
            )
            .unwrap();
            let n = run(&inp, |pts| {
                for p in pts.iter_mut() {
                    p.time -= 1e9;
                }
                w.write_points(pts).unwrap();
            });
            w.finish().unwrap();
            n
        })
    });
    g.finish();

    // Streaming: one second of a full-rate VLP-16 (289 536 points) with 100 Hz attitude and
    // 10 Hz RTK, fed record by record as a live loop does. The time per iteration is the share
    // of one core the live pipeline needs (1 ms = 0.1 %).
    let (one_s, pts_1s) = inputs(1.0);
    let mut g = c.benchmark_group("georef_streaming");
    g.throughput(Throughput::Elements(pts_1s));
    g.sample_size(10);
    g.bench_function("one_second_of_vlp16_at_full_rate", |b| {
        b.iter(|| run(&one_s, |_| {}))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
