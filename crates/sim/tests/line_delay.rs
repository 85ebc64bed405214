//! The simulator's static line delays mean what `lidarnav_sync::SyncConfig` means by them:
//! from a sample's stamp to the host being able to read the packet carrying it (its last
//! byte, for a serial line). A georeferencer configured with the scenario's delays must find
//! exactly them as the minimum of (host receive time − stamp).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_mip::{MipParser, MipRecord};
use lidarnav_sim::wire::{GPS_EPOCH_UNIX_S, GPS_UTC_LEAP_S};
use lidarnav_sim::{builtin, Channel, Payload, Sim, SimOptions};

#[test]
fn imu_line_delay_is_stamp_to_last_byte_read() {
    for baud in [921_600u32, 115_200] {
        let mut sc = builtin::builtin("square", 1).unwrap();
        sc.transport.imu_baud = baud;
        sc.transport.host_clock_drift_ppm = 0.0;
        let mut sim = Sim::new(
            &sc,
            SimOptions {
                truth: false,
                ..Default::default()
            },
        )
        .unwrap();
        let mut parser = MipParser::new();
        let mut min_delay = f64::INFINITY;
        let mut n = 0;
        while sim.time() < 5.0 {
            for o in sim.step_auto().unwrap() {
                let (Channel::ImuSerial, Payload::Raw(b)) = (o.channel, &o.payload) else {
                    continue;
                };
                parser.push(b);
                while let Some(p) = parser.next_packet() {
                    let MipRecord::Imu(s) = &p.record else {
                        continue;
                    };
                    let Some(ts) = s.gps() else { continue };
                    // the sample's simulation time, then its true host time
                    let unix = ts.gps_seconds() + GPS_EPOCH_UNIX_S - GPS_UTC_LEAP_S;
                    let t = unix - sc.transport.start_unix_s;
                    let stamp_host = sim.host_time(t);
                    min_delay = min_delay.min((o.log_time.0 - stamp_host.0) as f64 * 1e-9);
                    n += 1;
                }
            }
        }
        assert!(n > 400, "{n}");
        let want = sc.transport.imu_delay_s.max(62.0 * 10.0 / f64::from(baud));
        // never earlier than the delay; the host's reads (every 1–3 ms) catch the packet's
        // last byte within a few µs of its arrival at least once in 500 samples
        assert!(
            min_delay >= want - 1e-6 && min_delay < want + 30e-6,
            "baud {baud}: minimum delay {min_delay} s, configured {want} s"
        );
    }
}
