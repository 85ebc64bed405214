//! Georeferencing against an independent simulated drive with analytic ground truth (the
//! yard's planes): accuracy, the effect of ignoring the lever arm or the line delays, the
//! automatic misalignment estimate, and faults (float RTK, IMU dropouts, duplicated and
//! reordered packets, a LiDAR clock restart).
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use common::*;
use lidarnav_core::{Llh, Mounts};
use lidarnav_georef::{Georeferencer, Settings};

fn settings(s: &Scenario) -> Settings {
    let mut st = Settings {
        mounts: s.mounts,
        ..Default::default()
    };
    st.base.llh = Some(Llh::new(50.08, 14.42, 300.0));
    st.georef.misalignment.heading_deg = Some(s.misalignment_deg);
    st
}

fn turning(s: &Scenario, p: &lidarnav_core::CloudPoint) -> bool {
    s.yaw_rate(rel_time(p)) != 0.0
}

#[test]
fn accurate_with_lever_arm_and_delays_worse_without() {
    let sc = Scenario::default();
    let ev = sc.events();
    let mut g = Georeferencer::new(&settings(&sc)).unwrap();
    let pts = run(&mut g, &ev);
    let sum = g.summary();
    let all = errors(pts.iter());
    let turns = errors(pts.iter().filter(|p| turning(&sc, p)));
    eprintln!(
        "correct: n={} rms={:.4} max={:.4}; turns n={} rms={:.4}; {:?}",
        all.n, all.rms, all.max, turns.n, turns.rms, sum.dropped
    );
    assert!(all.n > 300_000, "{}", all.n);
    assert!(turns.n > 50_000);
    assert!(all.rms <= 1.5 * sc.range_sigma, "rms {}", all.rms);
    assert!(turns.rms <= 1.5 * sc.range_sigma, "turn rms {}", turns.rms);
    assert_eq!(
        sum.points_in,
        sum.points_out + sum.dropped.total() + sum.points_pending
    );

    // lever arm ignored
    let mut st = settings(&sc);
    st.mounts.antenna_xyz = [0.0; 3];
    let mut g = Georeferencer::new(&st).unwrap();
    let no_lever = errors(run(&mut g, &ev).iter());
    eprintln!("no lever arm: rms={:.4}", no_lever.rms);
    assert!(no_lever.rms > 3.0 * all.rms, "{}", no_lever.rms);

    // static line delays ignored
    let mut st = settings(&sc);
    st.sync.imu_line_delay_us = 0.0;
    st.sync.lidar_line_delay_us = 0.0;
    let mut g = Georeferencer::new(&st).unwrap();
    let pts = run(&mut g, &ev);
    let no_delay = errors(pts.iter().filter(|p| turning(&sc, p)));
    eprintln!("no delays: turn rms={:.4}", no_delay.rms);
    assert!(
        no_delay.rms > 1.25 * turns.rms,
        "{} vs {}",
        no_delay.rms,
        turns.rms
    );
}

#[test]
fn misalignment_is_estimated_and_as_good_as_the_truth() {
    let sc = Scenario {
        misalignment_deg: 12.0,
        seed: 2,
        ..Default::default()
    };
    let ev = sc.events();
    // 1. streaming, no configured value: estimated on the go
    let mut st = settings(&sc);
    st.georef.misalignment.heading_deg = None;
    let mut g = Georeferencer::new(&st).unwrap();
    let streamed = run(&mut g, &ev);
    let sum = g.summary();
    let m = &sum.misalignment;
    eprintln!("{m:?}");
    let applied = m.applied_deg.expect("applied");
    assert!((applied - 12.0).abs() < 0.5, "{applied}");
    let est = m.estimate.expect("estimate");
    assert!((est.heading_deg - 12.0).abs() < 0.5, "{est:?}");
    assert!(est.sigma_deg < 0.5);
    // before the estimate converged (≥ 20 m of straight driving) points were dropped, counted
    let unknown = sum.dropped.count("misalignment_unknown");
    assert!(unknown > 0);
    let first = streamed.iter().map(rel_time).fold(f64::INFINITY, f64::min);
    assert!(first * sc.speed >= 19.0, "first point at {first} s");

    // 2. offline two-pass: the estimate of pass 1 applied to the whole recording
    let mut g2 = Georeferencer::new(&st).unwrap();
    g2.set_misalignment_deg(applied);
    let two_pass = errors(run(&mut g2, &ev).iter());
    let mut gt = Georeferencer::new(&settings(&sc)).unwrap();
    let truth = errors(run(&mut gt, &ev).iter());
    let mut st0 = settings(&sc);
    st0.georef.misalignment.heading_deg = Some(0.0);
    let mut g0 = Georeferencer::new(&st0).unwrap();
    let uncorrected = errors(run(&mut g0, &ev).iter());
    eprintln!(
        "estimated {:.4}, true {:.4}, uncorrected {:.4}",
        two_pass.rms, truth.rms, uncorrected.rms
    );
    assert!(
        two_pass.rms <= truth.rms * 1.05,
        "{} vs {}",
        two_pass.rms,
        truth.rms
    );
    assert!(two_pass.n == truth.n);
    assert!(uncorrected.rms > 3.0 * truth.rms);
}

#[test]
fn faults_drop_and_count_but_never_emit_a_wrong_point() {
    let sc = Scenario {
        seed: 3,
        float_periods: vec![(5.0, 8.0)],
        imu_dropouts: vec![(11.0, 11.4)],
        duplicate_every: Some(50),
        reorder_every: Some(37),
        lidar_reset_at: Some(21.0),
        ..Default::default()
    };
    let ev = sc.events();
    let mut g = Georeferencer::new(&settings(&sc)).unwrap();
    let pts = run(&mut g, &ev);
    let sum = g.summary();
    let e = errors(pts.iter());
    eprintln!(
        "{:?}\n{:?}\nrms {:.4} max {:.4}",
        sum.dropped, sum.clock_events, e.rms, e.max
    );
    // every point is right (7σ of the range noise, plus a little for RTK and attitude noise)
    assert!(e.max < 0.16, "worst point {}", e.max);
    assert!(e.rms <= 1.5 * sc.range_sigma);
    // no point from the float period or the IMU gap
    for p in &pts {
        let t = rel_time(p);
        assert!(!(5.0..8.0).contains(&t), "point at {t} from float RTK");
        assert!(!(11.0..11.4).contains(&t), "point at {t} from the IMU gap");
    }
    // and every dropped point is counted by reason
    assert_eq!(sum.points_in, sum.points_out + sum.dropped.total());
    assert_eq!(sum.points_pending, 0);
    // 3 s of float RTK at ~12 000 points/s (plus the brackets around it)
    let float = sum.dropped.count("float_rtk");
    assert!((30_000..45_000).contains(&float), "{float}");
    let gap = sum.dropped.count("imu_gap");
    assert!((3_500..6_000).contains(&gap), "{gap}");
    assert!(sum.dropped.count("duplicate_packet") > 5_000);
    assert!(sum.dropped.count("clock_suspect") > 1_000);
    assert!(sum.clocks[0].jumps == 1, "{:?}", sum.clocks);
    assert_eq!(sum.rtk_by_mode.get("float_rtk"), Some(&30));

    // with --allow-float the float period is used (and is visibly worse there)
    let mut st = settings(&sc);
    st.georef.allow_float = true;
    let mut g = Georeferencer::new(&st).unwrap();
    let pts = run(&mut g, &ev);
    let fl = errors(pts.iter().filter(|p| (5.1..7.9).contains(&rel_time(p))));
    assert!(fl.n > 25_000);
    assert!(fl.rms > 2.0 * e.rms, "{}", fl.rms);
}

#[test]
fn first_fix_origin_and_mount_rotations() {
    // a LiDAR mounted yawed by 90° and rolled, an IMU pitched: the extrinsics are undone
    let mut mounts = Mounts::default();
    mounts.lidar.rpy_deg = [3.0, 0.0, 90.0];
    mounts.imu.rpy_deg = [0.0, -2.0, 180.0];
    let sc = Scenario {
        seed: 4,
        duration_s: 20.0,
        mounts,
        ..Default::default()
    };
    let ev = sc.events();
    let mut g = Georeferencer::new(&settings(&sc)).unwrap();
    let e = errors(run(&mut g, &ev).iter());
    assert!(e.rms <= 1.5 * sc.range_sigma, "{}", e.rms);
    // a wrong mount (yaw ignored) is far off
    let mut st = settings(&sc);
    st.mounts.lidar.rpy_deg = [3.0, 0.0, 0.0];
    let mut g = Georeferencer::new(&st).unwrap();
    let bad = errors(run(&mut g, &ev).iter());
    assert!(bad.rms > 5.0 * e.rms);
    // origin at the first fix: the whole cloud shifts by the first antenna position
    let mut st = settings(&sc);
    st.base.origin = lidarnav_georef::OriginMode::FirstFix;
    st.base.llh = None;
    let mut g = Georeferencer::new(&st).unwrap();
    let shifted = run(&mut g, &ev);
    let mut g = Georeferencer::new(&settings(&sc)).unwrap();
    let base = run(&mut g, &ev);
    assert_eq!(shifted.len(), base.len());
    let first_ant = ev
        .iter()
        .find_map(|e| match e {
            Event::Rtk(_, r) => Some(r.position),
            _ => None,
        })
        .unwrap();
    let lidarnav_georef::RtkPosition::BaselineNed(b) = first_ant else {
        panic!()
    };
    let off = lidarnav_core::geodesy::ned_to_enu(b);
    for (a, s) in base.iter().zip(&shifted).step_by(997) {
        assert!((a.x as f64 - off[0] - s.x as f64).abs() < 1e-3);
        assert!((a.y as f64 - off[1] - s.y as f64).abs() < 1e-3);
        assert!((a.z as f64 - off[2] - s.z as f64).abs() < 1e-3);
    }
}

/// Runs events through a georeferencer and returns each point with how long after its own
/// time it came out (the host time of the event that released it), s.
fn run_with_delay(
    g: &mut Georeferencer,
    events: &[Event],
) -> Vec<(lidarnav_core::CloudPoint, f64)> {
    let mut out = Vec::new();
    let mut tagged = Vec::new();
    for e in events {
        push_event(g, e, &mut out);
        let now = rel_host(e.host());
        tagged.extend(out.drain(..).map(|p| {
            let d = now - rel_time(&p);
            (p, d)
        }));
    }
    tagged
}

fn p99(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[(v.len() * 99 / 100).min(v.len() - 1)]
}

#[test]
fn rtk_extrapolation_places_points_sooner_and_still_right() {
    // straight driving and 60 °/s turns at 1.5 m/s, 10 Hz RTK arriving 80 ms late
    let sc = Scenario::default();
    let ev = sc.events();
    let mut g = Georeferencer::new(&settings(&sc)).unwrap();
    let waited = run_with_delay(&mut g, &ev);
    let mut st = settings(&sc);
    st.georef.max_rtk_extrapolation_ms = 200.0;
    let mut g = Georeferencer::new(&st).unwrap();
    let soon = run_with_delay(&mut g, &ev);
    let sum = g.summary();
    let d_wait = p99(waited.iter().map(|p| p.1).collect());
    let d_soon = p99(soon.iter().map(|p| p.1).collect());
    let e_wait = errors(waited.iter().map(|p| &p.0));
    let e_soon = errors(soon.iter().map(|p| &p.0));
    let turns = errors(soon.iter().map(|p| &p.0).filter(|p| turning(&sc, p)));
    eprintln!(
        "delay p99 {d_wait:.4} -> {d_soon:.4} s; rms {:.4} -> {:.4} (turns {:.4}), max {:.4} -> {:.4}; extrapolated {} of {}",
        e_wait.rms, e_soon.rms, turns.rms, e_wait.max, e_soon.max, sum.points_extrapolated, sum.points_out
    );
    assert!(d_wait > 0.08, "{d_wait}");
    assert!(d_soon < 0.02, "{d_soon}");
    assert!(sum.points_extrapolated > sum.points_out / 2);
    assert!(e_soon.n >= e_wait.n);
    // good enough for a 0.2 m obstacle map: rms within 2.5 cm on the whole and 3.5 cm in the
    // 60 °/s turns (the constant-velocity line cuts the corner; interpolation: 1.5 cm), no
    // point off by 20 cm
    assert!(e_soon.rms <= 0.025, "{}", e_soon.rms);
    assert!(turns.rms <= 0.035, "{}", turns.rms);
    assert!(
        e_soon.max < 0.2,
        "{} (interpolated: {})",
        e_soon.max,
        e_wait.max
    );
}

#[test]
fn rtk_extrapolation_never_bridges_a_float_period() {
    let sc = Scenario {
        seed: 3,
        float_periods: vec![(5.0, 8.0)],
        ..Default::default()
    };
    let ev = sc.events();
    let mut st = settings(&sc);
    st.georef.max_rtk_extrapolation_ms = 200.0;
    let mut g = Georeferencer::new(&st).unwrap();
    let pts = run(&mut g, &ev);
    let sum = g.summary();
    let e = errors(pts.iter());
    assert!(e.max < 0.16, "worst point {}", e.max);
    // the last fixed position before the float period is at 4.9 s: nothing is placed more
    // than 200 ms after it, and nothing from the float positions
    for p in &pts {
        let t = rel_time(p);
        assert!(
            !(5.1..8.0).contains(&t),
            "point at {t} inside the float period"
        );
    }
    assert_eq!(sum.points_in, sum.points_out + sum.dropped.total());
    assert!(sum.dropped.count("float_rtk") > 30_000);
}

fn rel_host(h: lidarnav_core::HostTime) -> f64 {
    h.as_secs_f64() - HOST0_S
}
