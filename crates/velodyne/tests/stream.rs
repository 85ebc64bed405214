//! Streaming behaviour on encoder-made packets: revolution cuts with a limited field of view
//! and a configurable cut angle, and point times across the top-of-hour wrap.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_core::HostTime;
use lidarnav_velodyne::*;

/// Packets of a sensor spinning at 10 Hz (0.4° per block) starting at `az0`, firing only
/// while its azimuth is inside `[fov_lo, fov_hi)` (a VLP-16 with a limited FOV sends no
/// packets outside it). Returns (payload, toh_us).
fn sweep(az0: f64, packets: usize, fov: Option<(f64, f64)>, toh0: u32) -> Vec<([u8; 1206], u32)> {
    let mut out = Vec::new();
    let mut az = az0;
    let mut toh = toh0 as u64;
    let mut made = 0;
    while made < packets {
        let blocks: [EncodeBlock; 12] = std::array::from_fn(|b| {
            EncodeBlock::uniform((az + 0.4 * b as f64).rem_euclid(360.0), 5.0, 9)
        });
        let inside = match fov {
            Some((lo, hi)) => (0..12).all(|b| {
                let a = (az + 0.4 * b as f64).rem_euclid(360.0);
                a >= lo && a < hi
            }),
            None => true,
        };
        if inside {
            let t = (toh % 3_600_000_000) as u32;
            out.push((
                encode_data_packet(&blocks, t, ReturnMode::Strongest, MODEL_VLP16).unwrap(),
                t,
            ));
            made += 1;
        }
        az = (az + 4.8).rem_euclid(360.0);
        toh += 1327; // 12 × 110.592 µs
    }
    out
}

#[test]
fn limited_fov_sweeps_are_revolutions() {
    // FOV 90°..270°, cut angle 0° (in the gap): every sweep is one revolution
    let pkts = sweep(90.0, 37 * 4, Some((90.0, 270.0)), 0);
    let mut asm = RevolutionAssembler::new(Decoder::new(DecoderConfig::default()), 0.0);
    let mut revs = Vec::new();
    for (p, _) in &pkts {
        revs.extend(asm.push(p, 0.0).unwrap().0);
    }
    while let Some(r) = asm.finish() {
        revs.push(r);
    }
    assert_eq!(
        revs.len(),
        4,
        "{:?}",
        revs.iter().map(|r| r.points.len()).collect::<Vec<_>>()
    );
    for r in &revs {
        assert_eq!(r.points.len(), 37 * 384);
        let (lo, hi) = r.points.iter().fold((360f32, 0f32), |(l, h), p| {
            (l.min(p.azimuth), h.max(p.azimuth))
        });
        assert!(lo >= 90.0 && hi < 270.0, "{lo}..{hi}");
    }
    assert!(revs[1].complete && revs[2].complete);
}

#[test]
fn cut_angle_is_configurable() {
    let pkts = sweep(0.0, 75 * 3, None, 0);
    let mut asm = RevolutionAssembler::new(Decoder::new(DecoderConfig::default()), 180.0);
    let mut revs = Vec::new();
    for (p, _) in &pkts {
        revs.extend(asm.push(p, 0.0).unwrap().0);
    }
    // 3 turns from 0°, cut at 180°: pieces 0–180, 180–180, 180–180, 180–0
    assert_eq!(revs.len(), 3);
    for r in &revs[1..] {
        let first = r.points[0].azimuth;
        let last = r.points.last().unwrap().azimuth;
        assert!((180.0..180.5).contains(&first), "{first}");
        assert!((179.0..180.0).contains(&last), "{last}");
        assert_eq!(r.points.len(), 900 * 32);
    }
}

#[test]
fn times_stay_monotonic_across_the_top_of_the_hour() {
    // host clock: 2026-12-14 09:59:59.9 UTC; the sensor's µs counter wraps after ~75 packets
    let hour = 1_797_238_800.0 + 9.0 * 3600.0;
    let host0 = hour + 3599.9;
    let pkts = sweep(0.0, 150, None, 3_599_900_000);
    assert!(
        pkts.iter().any(|(_, t)| *t < 1_000_000),
        "the counter wraps"
    );
    let mut res = TimeResolver::new();
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut pts = Vec::new();
    let mut last = f64::MIN;
    for (i, (p, toh)) in pkts.iter().enumerate() {
        let host = HostTime::from_secs_f64(host0 + i as f64 * 1.327e-3 + 0.0004);
        let (h, src) = res.hour_start(*toh, Some(host));
        assert_eq!(src, TimeSource::Host);
        pts.clear();
        dec.decode(p, h, &mut pts).unwrap();
        for q in &pts {
            assert!(q.time > last, "packet {i}: {} after {last}", q.time);
            last = q.time;
        }
        // within a millisecond of the host clock
        assert!((pts[0].time - host.as_secs_f64()).abs() < 1e-3);
    }
    assert!(last > hour + 3600.0);
}
