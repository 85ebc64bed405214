//! Arbitrary bytes on the three wire adapters, at arbitrary (mostly increasing) host times:
//! nothing may panic, and the summary must account for every LiDAR point.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarnav_core::HostTime;
use lidarnav_georef::{Settings, WireGeoreferencer};

const T0: i64 = 1_781_517_600_000_000_000;

fuzz_target!(|data: &[u8]| {
    let mut s = Settings::default();
    s.georef.misalignment.heading_deg = Some(0.0);
    s.sync.window_s = 0.05;
    let Ok(mut g) = WireGeoreferencer::new(&s) else {
        return;
    };
    let mut out = Vec::new();
    let mut host = T0;
    // records: [kind, dt_lo, dt_hi, len_lo, len_hi, bytes...]
    let mut rest = data;
    while rest.len() >= 5 {
        let kind = rest[0] % 3;
        let dt = i64::from(u16::from_le_bytes([rest[1], rest[2]])) - 1000;
        let len = usize::from(u16::from_le_bytes([rest[3], rest[4]])) % 1300;
        rest = &rest[5..];
        let n = len.min(rest.len());
        let (chunk, tail) = rest.split_at(n);
        rest = tail;
        host = host.saturating_add(dt * 10_000);
        let h = HostTime(host);
        match kind {
            0 => {
                // a VLP-16 packet: pad short chunks to the packet length so the decoder's
                // field checks (not only its length check) see fuzzed bytes
                let mut p = chunk.to_vec();
                if p.len() < 1206 && p.len() > 600 {
                    p.resize(1206, 0xff);
                }
                g.push_lidar_packet(h, &p, &mut out)
            }
            1 => g.push_imu_bytes(h, chunk, &mut out),
            _ => g.push_gnss_bytes(h, chunk, &mut out),
        }
    }
    g.finish(&mut out);
    let sum = g.summary();
    assert_eq!(sum.points_out as usize, out.len());
    assert_eq!(sum.points_in, sum.points_out + sum.dropped.total());
    for p in &out {
        assert!(p.x.is_finite() && p.y.is_finite() && p.z.is_finite() && p.time.is_finite());
    }
});
