//! Clock synchronisation against simulated sensor clocks whose true offset is known.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_core::HostTime;
use lidarnav_sync::{ClockConfig, ClockEvent, ClockState, ClockSync, Rejected, SyncConfig};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp};

const HOST0: i64 = 1_765_000_000_000_000_000; // ns

/// A simulated sensor: sensor time = (host − offset) · (1 + drift); arrival = event + delay + jitter.
struct Sensor {
    offset_s: f64,
    drift: f64,
    delay_s: f64,
    rng: ChaCha8Rng,
    jitter: Exp<f64>,
}

impl Sensor {
    fn new(offset_s: f64, drift_ppm: f64, delay_s: f64, mean_jitter_s: f64, seed: u64) -> Self {
        Sensor {
            offset_s,
            drift: drift_ppm * 1e-6,
            delay_s,
            rng: ChaCha8Rng::seed_from_u64(seed),
            jitter: Exp::new(1.0 / mean_jitter_s).unwrap(),
        }
    }
    /// (arrival host time, sensor stamp) of an event at host time `t` (s after HOST0).
    fn sample(&mut self, t: f64) -> (HostTime, f64) {
        let j = self.jitter.sample(&mut self.rng);
        let arrival = HostTime(HOST0).add_secs(t + self.delay_s + j);
        (arrival, self.stamp(t))
    }
    fn stamp(&self, t: f64) -> f64 {
        (t - self.offset_s) * (1.0 + self.drift) + 1000.0
    }
    /// True host time of a sensor stamp.
    fn truth(&self, stamp: f64) -> HostTime {
        HostTime(HOST0).add_secs((stamp - 1000.0) / (1.0 + self.drift) + self.offset_s)
    }
}

fn cfg(delay_s: f64) -> ClockConfig {
    ClockConfig {
        line_delay_s: delay_s,
        ..SyncConfig::default().imu_clock()
    }
}

#[test]
fn minimum_over_window_recovers_offset() {
    let mut s = Sensor::new(0.25, 0.0, 0.001409, 0.0004, 1);
    let mut c = ClockSync::new("imu", cfg(0.001409));
    let mut worst_after_lock: f64 = 0.0;
    for i in 0..(125 * 20) {
        let t = i as f64 / 125.0;
        let (h, st) = s.sample(t);
        let r = c.push(h, st).unwrap();
        let err = r.host.secs_since(s.truth(st));
        // the running minimum of the initial window is never below the true offset; once
        // locked, the fitted envelope (offset and drift) may err by its own noise either way
        assert!(
            r.settled || err >= -1e-9,
            "converted time before the true one: {err}"
        );
        if r.settled {
            worst_after_lock = worst_after_lock.max(err.abs());
        }
    }
    assert_eq!(c.state(), ClockState::Locked);
    // the minimum of 1250 exponential jitters of mean 0.4 ms is well under 20 µs
    assert!(worst_after_lock < 20e-6, "{worst_after_lock}");
    let rep = c.report();
    assert!(rep.locked_offset_s.is_some());
    assert_eq!(rep.jumps, 0);
}

#[test]
fn ignoring_the_static_delay_is_off_by_the_delay() {
    let mut s = Sensor::new(0.25, 0.0, 0.003195, 0.0001, 2);
    let mut with = ClockSync::new("lidar", cfg(0.003195));
    let mut without = ClockSync::new("lidar", cfg(0.0));
    let mut last = (0.0, 0.0);
    for i in 0..(754 * 12) {
        let t = i as f64 / 754.0;
        let (h, st) = s.sample(t);
        let a = with.push(h, st).unwrap();
        let b = without.push(h, st).unwrap();
        last = (
            a.host.secs_since(s.truth(st)),
            b.host.secs_since(s.truth(st)),
        );
    }
    assert!(last.0.abs() < 20e-6, "{last:?}");
    assert!((last.1 - 0.003195).abs() < 20e-6, "{last:?}");
}

#[test]
fn drift_is_tracked_and_reported() {
    for drift in [-80.0, 50.0] {
        let mut s = Sensor::new(-3.0, drift, 0.001409, 0.0003, 3);
        let mut c = ClockSync::new("imu", cfg(0.001409));
        let mut worst: f64 = 0.0;
        for i in 0..(125 * 120) {
            let t = i as f64 / 125.0;
            let (h, st) = s.sample(t);
            let r = c.push(h, st).unwrap();
            if t > 50.0 {
                worst = worst.max(r.host.secs_since(s.truth(st)).abs());
            }
        }
        let rep = c.report();
        // without tracking, 120 s at 50 ppm would be 6 ms off
        assert!(worst < 300e-6, "drift {drift}: worst error {worst}");
        assert!((rep.drift_ppm - drift).abs() < 10.0, "{drift}: {rep:?}");
    }
}

#[test]
fn clock_reset_is_detected_and_no_sample_is_wrong() {
    let mut s = Sensor::new(0.0, 0.0, 0.001409, 0.0003, 4);
    let mut c = ClockSync::new("imu", cfg(0.001409));
    let mut rejected = 0;
    let mut after = 0;
    for i in 0..(125 * 40) {
        let t = i as f64 / 125.0;
        if (t - 25.0).abs() < 1e-9 {
            // the sensor restarts: its clock starts again from zero
            s.offset_s = 25.0;
        }
        let (h, mut st) = s.sample(t);
        if s.offset_s > 0.0 {
            st -= 1000.0;
        }
        let truth = if s.offset_s > 0.0 {
            s.truth(st + 1000.0)
        } else {
            s.truth(st)
        };
        match c.push(h, st) {
            Ok(r) => {
                let err = r.host.secs_since(truth);
                assert!(err.abs() < 1e-3, "t={t}: wrong by {err} s");
                if t > 25.0 {
                    after += 1;
                }
            }
            Err(Rejected::Suspect) => rejected += 1,
            Err(e) => panic!("{e}"),
        }
    }
    let ev = c.drain_events();
    assert!(
        ev.iter().any(|e| matches!(e, ClockEvent::Jump { .. })),
        "{ev:?}"
    );
    assert_eq!(c.report().jumps, 1);
    // confirmation takes ~0.2 s of samples at 125 Hz
    assert!((20..=40).contains(&rejected), "{rejected}");
    assert!(after > 1500);
}

#[test]
fn latency_burst_is_an_outlier_not_a_jump() {
    let mut s = Sensor::new(0.0, 0.0, 0.003195, 0.0001, 5);
    let mut c = ClockSync::new("lidar", cfg(0.003195));
    let mut rejected = 0;
    for i in 0..(754 * 15) {
        let t = i as f64 / 754.0;
        let (mut h, st) = s.sample(t);
        if (12.0..12.01).contains(&t) {
            // a 40 ms stall drains over 10 ms: late, decreasing delays
            h = h.add_secs(0.04 - (t - 12.0));
        }
        match c.push(h, st) {
            Ok(r) => assert!(r.host.secs_since(s.truth(st)).abs() < 1e-3),
            Err(_) => rejected += 1,
        }
    }
    let rep = c.report();
    assert_eq!(rep.jumps, 0);
    assert!(
        rejected > 0 && rep.outliers == rejected,
        "{rep:?} {rejected}"
    );
}

#[test]
fn top_of_hour_wrap_is_unwrapped_including_reordering() {
    let conf = SyncConfig::default().lidar_clock();
    let mut c = ClockSync::new("lidar", conf);
    // stamps = seconds since the top of the hour, starting just before the wrap
    let start = 3590.0;
    let mut order: Vec<usize> = (0..20_000).collect();
    // swap neighbours around the wrap (t = 10 s → index 7540)
    order.swap(7540, 7541);
    order.swap(7538, 7542);
    for &i in &order {
        let t = i as f64 / 754.0;
        let stamp = (start + t) % 3600.0;
        let h = HostTime(HOST0).add_secs(t + 0.003195 + 0.00001);
        let r = c.push(h, stamp).unwrap();
        let err = r.host.secs_since(HostTime(HOST0).add_secs(t));
        assert!(err.abs() < 5e-5, "i={i}: {err}");
        // a point stamped slightly after the packet, across the wrap, maps next to it
        let p = r.host_of((stamp + 0.0005) % 3600.0);
        assert!((p.secs_since(r.host) - 0.0005).abs() < 1e-6);
    }
    assert_eq!(c.report().wraps, 1);
    assert_eq!(c.report().jumps, 0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    /// Whatever the offset and jitter, an accepted sample is never converted to a time before
    /// its true time, and never later than the first sample's jitter.
    #[test]
    fn conversion_error_bounded_by_running_minimum(offset in -1.0e6f64..1.0e6, mean_jitter in 1e-5f64..5e-3, seed in 0u64..1000) {
        let mut s = Sensor::new(offset, 0.0, 0.002, mean_jitter, seed);
        let mut c = ClockSync::new("x", cfg(0.002));
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 7);
        let mut t = 0.0;
        let mut first_err = None;
        for _ in 0..400 {
            t += rng.gen_range(0.001..0.02);
            let (h, st) = s.sample(t);
            if let Ok(r) = c.push(h, st) {
                let err = r.host.secs_since(s.truth(st));
                let f = *first_err.get_or_insert(err);
                prop_assert!(err >= -2e-6, "{err}");
                prop_assert!(err <= f + 2e-6, "{err} > {f}");
            }
        }
    }
}

/// A drifting clock (the relative drift of the simulator's VLP-16 and host clocks, −20 and
/// +12 ppm) is followed from the end of the initial window on: converted times stay within a
/// few tens of µs of the truth and never step (each window raising the offset at once made a
/// 0.3 ms saw-tooth with 0.3 ms steps, which the georeferencing tests saw as misplaced points).
#[test]
fn drift_is_followed_without_steps() {
    for (drift, delay, jitter, rate) in [
        (-32.0, 0.003195, 0.00005, 754.0),
        (32.0, 0.003195, 0.00005, 754.0),
        (-12.0, 0.002082, 0.001, 100.0),
    ] {
        let mut s = Sensor::new(0.5, drift, delay, jitter, 9);
        let mut c = ClockSync::new("x", cfg(delay));
        let (mut worst, mut worst_step, mut last): (f64, f64, Option<f64>) = (0.0, 0.0, None);
        let n = (rate * 60.0) as usize;
        for i in 0..n {
            let t = i as f64 / rate;
            let (h, st) = s.sample(t);
            let r = c.push(h, st).unwrap();
            let err = r.host.secs_since(s.truth(st));
            if r.settled {
                worst = worst.max(err.abs());
                if let Some(l) = last {
                    worst_step = worst_step.max((err - l).abs());
                }
                last = Some(err);
            }
        }
        let rep = c.report();
        assert!(
            worst < 40e-6,
            "drift {drift}: worst error {worst} s, {rep:?}"
        );
        assert!(worst_step < 15e-6, "drift {drift}: step {worst_step} s");
        assert!((rep.drift_ppm - drift).abs() < 2.0, "{drift}: {rep:?}");
    }
}
