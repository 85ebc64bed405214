//! Acceptance tests on the project's simulator (lidarnav-sim): the real wire bytes of a VLP-16,
//! a MIP IMU and an SBP RTK receiver at host receive times, through the wire adapters and the
//! georeferencer, compared with the simulator's truth.
//!
//! Every output point is matched to the simulator return it came from (its ring and firing
//! time; the simulator's `LabelledPoint::ring` is the laser id, the output's `ring` the rank by
//! elevation, so the laser table maps one to the other) and scored by its distance to the true
//! surface that return hit (`World::surface_distance`, as the simulator's own geometry test
//! does). The criterion: with fixed RTK that RMS is at most 1.5× the range noise.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_core::{CloudPoint, DVec3, Llh, Pose2};
use lidarnav_georef::{Settings, WireGeoreferencer};
use lidarnav_sim::lidar::FIRING_CYCLE_S;
use lidarnav_sim::scenario::{Dropout, RtkMode, RtkSegment, SensorKind};
use lidarnav_sim::{
    builtin, Channel, Driver, LabelledPoint, Payload, Scenario, Sim, SimOptions, Trajectory,
    Vlp16Calibration, World,
};

/// Straight for `straight_s` at 1.5 m/s, then 90° turns at 60°/s alternating with 3 s straights.
fn drive(duration: f64, straight_s: f64) -> Trajectory {
    let (v, w) = (1.5, 60f64.to_radians());
    let dt = 0.02;
    let (mut x, mut y, mut yaw) = (-12.0, -6.0, 0.0f64);
    let mut samples = Vec::new();
    let mut t = 0.0;
    while t <= duration + 1e-9 {
        samples.push((t, Pose2::new(x, y, yaw)));
        let c = t - straight_s;
        let rate = if c < 0.0 {
            0.0
        } else {
            let k = c % 4.5;
            if k < 1.5 {
                // alternate left and right turns
                if ((c / 4.5) as i64) % 2 == 0 {
                    w
                } else {
                    -w
                }
            } else {
                0.0
            }
        };
        x += v * dt * (yaw + rate * dt / 2.0).cos();
        y += v * dt * (yaw + rate * dt / 2.0).sin();
        yaw += rate * dt;
        t += dt;
    }
    Trajectory { samples }
}

/// Whether the drive of [`drive`] is turning at time `t`.
fn turning(t: f64, straight_s: f64) -> bool {
    let c = t - straight_s;
    c >= 0.0 && c % 4.5 < 1.5
}

struct Run {
    straight_s: f64,
    outputs: Vec<lidarnav_sim::SensorOutput>,
    points: Vec<LabelledPoint>,
    sim_start_unix: f64,
    range_sigma: f64,
    truth_misalignment: f64,
    base: Llh,
    base_enu: [f64; 3],
    imu_delay_s: f64,
    lidar_delay_s: f64,
    mounts: lidarnav_core::Mounts,
    world: World,
}

fn simulate(sc: Scenario, duration: f64, straight_s: f64, seed: u64) -> Run {
    let mut sim = Sim::new(
        &sc,
        SimOptions {
            seed,
            collect_points: true,
            truth: false,
            ..Default::default()
        },
    )
    .unwrap();
    sim.set_driver(Driver::Trajectory(drive(duration, straight_s)));
    let mut outputs = Vec::new();
    let mut points = Vec::new();
    while sim.time() < duration {
        outputs.extend(sim.step_auto().unwrap());
        points.extend(sim.take_points());
    }
    outputs.extend(sim.finish());
    points.extend(sim.take_points());
    let enu = lidarnav_core::EnuFrame::new(sc.origin);
    Run {
        straight_s,
        outputs,
        points,
        sim_start_unix: sc.transport.start_unix_s,
        range_sigma: sc.sensors.lidar_range_sigma_m,
        truth_misalignment: sc.sensors.imu_heading_misalignment_deg,
        base: enu.to_llh(sc.base_station_enu),
        base_enu: sc.base_station_enu,
        imu_delay_s: sc.transport.imu_delay_s,
        lidar_delay_s: sc.transport.lidar_delay_s,
        mounts: sc.rover.mounts,
        world: World::new(&sc),
    }
}

fn scenario() -> Scenario {
    let mut sc = builtin::builtin("square", 1).unwrap();
    // an IMU good enough that georeferencing can reach the LiDAR's own accuracy (the
    // datasheet's 0.8° heading noise alone would move a point 10 m away by 14 cm)
    sc.sensors.imu_heading_sigma_deg = 0.02;
    sc.sensors.imu_roll_pitch_sigma_deg = 0.02;
    sc
}

fn settings(r: &Run) -> Settings {
    let mut s = Settings {
        mounts: r.mounts,
        ..Default::default()
    };
    s.base.llh = Some(r.base);
    // The static line delays: the simulator defines them as `SyncConfig` does (stamp to the
    // host reading the packet; for the serial line, its last byte).
    s.sync.imu_line_delay_us = r.imu_delay_s * 1e6;
    s.sync.lidar_line_delay_us = r.lidar_delay_s * 1e6;
    s.georef.misalignment.heading_deg = Some(r.truth_misalignment);
    s
}

fn georef(r: &Run, s: &Settings) -> (Vec<CloudPoint>, lidarnav_georef::GeorefSummary) {
    georef_until(r, s, f64::INFINITY)
}

/// Georeferences what the host received in the first `until_s` seconds of the run.
fn georef_until(
    r: &Run,
    s: &Settings,
    until_s: f64,
) -> (Vec<CloudPoint>, lidarnav_georef::GeorefSummary) {
    let mut g = WireGeoreferencer::new(s).unwrap();
    let mut out = Vec::new();
    for o in &r.outputs {
        if o.log_time.0 as f64 * 1e-9 - r.sim_start_unix > until_s {
            break;
        }
        let Payload::Raw(b) = &o.payload else {
            continue;
        };
        match o.channel {
            Channel::LidarData => g.push_lidar_packet(o.log_time, b, &mut out),
            Channel::ImuSerial => g.push_imu_bytes(o.log_time, b, &mut out),
            Channel::GnssSerial => g.push_gnss_bytes(o.log_time, b, &mut out),
            _ => {}
        }
    }
    g.finish(&mut out);
    (out, g.summary())
}

/// How the output of a run compares with the simulator's truth.
#[derive(Debug)]
struct Score {
    /// Output points.
    n: usize,
    /// Share of the output matched to a labelled simulator return.
    share: f64,
    /// RMS distance of the matched output points to the true surface their return hit, m.
    surface_rms: f64,
    /// RMS of |output − the simulator's world point| (the georeferencing error alone), m.
    point_rms: f64,
    /// Largest |output − the simulator's world point|, m.
    point_max: f64,
    /// Output points more than 0.1 m from the simulator's world point of their return.
    wrong: usize,
    /// `point_rms` over the points fired while the rover turns (60°/s), m.
    turn_point_rms: f64,
    /// The output's time minus the true firing time: median, and the lowest and highest
    /// median of a 20 ms block once both clocks have settled (sim time ≥ 10.5 s), µs.
    time_offset_us: [f64; 3],
}

/// Length of the blocks over which the output's clock error is measured, s.
const BLOCK_S: f64 = 0.02;

/// Ring (rank by elevation, as [`CloudPoint::ring`] numbers them) of each VLP-16 laser id (as
/// [`LabelledPoint::ring`] numbers them), from the simulator's own laser table.
fn ring_of_laser() -> [u8; 16] {
    let el = Vlp16Calibration::default().elevation_deg;
    std::array::from_fn(|l| el.iter().filter(|e| **e < el[l]).count() as u8)
}

/// Matches every output point to the simulator return it came from and measures it against
/// the truth in the simulator's world frame (ENU at `sc.origin`; the output is ENU at the
/// base, `base_station_enu` in the world: the two tangent planes are a few µrad apart here).
///
/// The output's time of a point carries the georeferencer's clock error (LiDAR clock and GPS
/// clock onto the host clock: µs once settled, up to drift × window while the initial window
/// settles, with a step when it closes). That error is measured per 20 ms block, robustly:
/// for a sample of the outputs, the firing of the same ring within ±6 ms whose point is
/// nearest; the median time difference of each block. A point is then matched to the firing
/// of its ring nearest its time corrected by the error of its own block or of a neighbouring
/// one (so a step inside a block matches the points on both sides of it), the candidate whose
/// point is nearest, within half a firing cycle (one firing per candidate). An unmatched
/// output point counts against `share`.
fn score(r: &Run, pts: &[CloudPoint]) -> Score {
    let gps_minus_unix = -315_964_800.0 + 18.0;
    let ring_of = ring_of_laser();
    let mut by_ring: Vec<Vec<&LabelledPoint>> = vec![Vec::new(); 16];
    for p in &r.points {
        by_ring[ring_of[p.ring as usize] as usize].push(p);
    }
    for v in &mut by_ring {
        v.sort_by(|a, b| a.time.total_cmp(&b.time));
    }
    let base = DVec3::from_array(r.base_enu);
    let sim_t = |p: &CloudPoint| p.time - gps_minus_unix - r.sim_start_unix;
    let out_pos = |p: &CloudPoint| DVec3::new(p.x as f64, p.y as f64, p.z as f64) + base;
    let block = |t: f64| (t.max(0.0) / BLOCK_S) as usize;
    let mut dts: Vec<Vec<f64>> = Vec::new();
    for p in pts.iter().step_by(31) {
        let t = sim_t(p);
        let Some(v) = by_ring.get(p.ring as usize) else {
            continue;
        };
        let (a, b) = (
            v.partition_point(|l| l.time < t - 6e-3),
            v.partition_point(|l| l.time < t + 6e-3),
        );
        let q = out_pos(p);
        let Some(l) = v[a..b]
            .iter()
            .min_by(|x, y| (x.world - q).length().total_cmp(&(y.world - q).length()))
        else {
            continue;
        };
        let k = block(t);
        if dts.len() <= k {
            dts.resize(k + 1, Vec::new());
        }
        dts[k].push(t - l.time);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    };
    let mut all: Vec<f64> = dts.iter().flatten().copied().collect();
    let overall = median(&mut all).unwrap_or(0.0);
    let mut offsets: Vec<Option<f64>> = dts
        .iter_mut()
        .map(|v| if v.len() >= 10 { median(v) } else { None })
        .collect();
    // While the rover turns, an attitude error turns the scan about the vertical, which the
    // nearest-point matching above cannot tell from a time offset (both move a point along
    // its scan line): there the clock error is interpolated between the straight blocks
    // around the turn (it changes by µs over a turn), so that rotation errors are measured.
    let in_turn = |b: usize| {
        let (t0, t1) = (b as f64 * BLOCK_S - 0.05, (b + 1) as f64 * BLOCK_S + 0.05);
        turning(t0, r.straight_s)
            || turning(t1, r.straight_s)
            || turning((t0 + t1) / 2.0, r.straight_s)
    };
    let measured = offsets.clone();
    for (b, o) in offsets.iter_mut().enumerate() {
        if !in_turn(b) {
            continue;
        }
        let before = (0..b).rev().find_map(|k| {
            (!in_turn(k))
                .then_some(measured[k])
                .flatten()
                .map(|o| (k, o))
        });
        let after = (b + 1..measured.len()).find_map(|k| {
            (!in_turn(k))
                .then_some(measured[k])
                .flatten()
                .map(|o| (k, o))
        });
        *o = match (before, after) {
            (Some((k0, o0)), Some((k1, o1))) => {
                Some(o0 + (o1 - o0) * (b - k0) as f64 / (k1 - k0) as f64)
            }
            (Some((_, o)), None) | (None, Some((_, o))) => Some(o),
            (None, None) => None,
        };
    }
    let (mut matched, mut wrong, mut s2, mut e2, mut emax) = (0usize, 0usize, 0.0, 0.0, 0.0f64);
    let (mut turn_n, mut turn_e2) = (0usize, 0.0);
    for p in pts {
        let t0 = sim_t(p);
        let Some(v) = by_ring.get(p.ring as usize) else {
            continue;
        };
        let q = out_pos(p);
        let k = block(t0);
        let mut cands: Vec<f64> = [k.wrapping_sub(1), k, k + 1]
            .iter()
            .filter_map(|&b| offsets.get(b).copied().flatten())
            .collect();
        if cands.is_empty() {
            cands.push(overall);
        }
        let best = cands
            .iter()
            .filter_map(|o| {
                let t = t0 - o;
                let i = v.partition_point(|a| a.time < t);
                [i.wrapping_sub(1), i]
                    .into_iter()
                    .filter_map(|k| v.get(k))
                    .min_by(|a, b| (a.time - t).abs().total_cmp(&(b.time - t).abs()))
                    .filter(|l| (l.time - t).abs() <= 0.5 * FIRING_CYCLE_S)
            })
            .min_by(|a, b| (a.world - q).length().total_cmp(&(b.world - q).length()));
        let Some(l) = best else { continue };
        let Some(d) = r.world.surface_distance(l.id, q, l.time) else {
            continue;
        };
        matched += 1;
        s2 += d * d;
        let e = (q - l.world).length();
        e2 += e * e;
        emax = emax.max(e);
        if turning(l.time, r.straight_s) {
            turn_n += 1;
            turn_e2 += e * e;
        }
        if e > 0.1 {
            wrong += 1;
        }
    }
    let m = matched.max(1) as f64;
    let settled = block(10.5);
    let (lo, hi) = offsets
        .iter()
        .enumerate()
        .filter(|(b, _)| *b >= settled)
        .filter_map(|(_, o)| *o)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), o| {
            (a.min(o), b.max(o))
        });
    Score {
        time_offset_us: [overall * 1e6, lo * 1e6, hi * 1e6],
        n: pts.len(),
        share: matched as f64 / pts.len().max(1) as f64,
        surface_rms: (s2 / m).sqrt(),
        point_rms: (e2 / m).sqrt(),
        point_max: emax,
        wrong,
        turn_point_rms: (turn_e2 / turn_n.max(1) as f64).sqrt(),
    }
}

fn show(what: &str, s: &Score) {
    eprintln!(
        "{what}: {} points, matched {:.4}, rms to the true surfaces {:.4} m, georef error rms {:.4} m (max {:.4}, {} over 0.1 m; in turns {:.4} m), time offset {:.1?} µs",
        s.n, s.share, s.surface_rms, s.point_rms, s.point_max, s.wrong, s.turn_point_rms, s.time_offset_us
    );
}

/// Fixed RTK, 1.5 m/s, 60°/s turns: the cloud lies on the true surfaces within 1.5× the range
/// noise, no point is wrong, the output's time stamps are the true firing times; ignoring the
/// lever arm or the static line delays makes it measurably worse.
///
/// Why the line delays show in the georeferencing error and not in the distance to the
/// surfaces: ignoring both shifts the LiDAR by its 3.2 ms and the IMU (and with it the RTK,
/// converted with the IMU's GPS clock) by 1.4 ms, so the net error is 1.8 ms; in a 60°/s turn
/// that rotates the scan by 1.9 mrad (19 mm at 10 m), along the scan lines, i.e. mostly within
/// the ground and wall surfaces the points lie on. The distance to the true point sees it.
fn accuracy(duration: f64, straight_s: f64) {
    let r = simulate(scenario(), duration, straight_s, 11);
    let (pts, sum) = georef(&r, &settings(&r));
    let s = score(&r, &pts);
    show("true settings", &s);
    eprintln!("points in {}, dropped {:?}", sum.points_in, sum.dropped);
    assert!(s.n as f64 > 100_000.0 * (duration - 2.0), "{}", s.n);
    assert!(s.share > 0.99, "{s:?}");
    let limit = 1.5 * r.range_sigma;
    assert!(s.surface_rms <= limit, "{s:?}, limit {limit}");
    // no wrong point: each output point within 0.1 m of the simulator's point of its return
    // (RTK noise and IMU noise make a few cm)
    assert_eq!(s.wrong, 0, "{s:?}");
    // the output's times are the firing times: the clocks are followed through their drift
    // (a saw-tooth of up to 0.5 ms with 0.3 ms steps before the envelope fit)
    assert!(s.time_offset_us[0].abs() < 25.0, "{s:?}");
    // … and every 20 ms block's clock error lies in one narrow band: issue #18's "attitude
    // glitch" (100 of these 4.09 M points 0.14–0.53 m off at t = 19.9–20 s, as if the scan
    // had turned 1.2°) was the old sync's saw-tooth — its offset stepped by 0.3 ms when a
    // window closed, and a scoring that matched by time put those points on the firing six
    // cycles away. With the old sync (bbc32ed^) this run gives blocks from −536 to −173 µs
    // (overall −275 µs) and the same positions (0 points over 0.1 m, max 4.5 cm); now −56 to
    // +105 µs (the spread is the straight blocks' matching noise)
    assert!(
        s.time_offset_us[2] - s.time_offset_us[1] < 250.0,
        "clock error per block spreads over {s:?}"
    );

    let mut no_lever = settings(&r);
    no_lever.mounts.antenna_xyz = [0.0; 3];
    let (p2, _) = georef(&r, &no_lever);
    let s_lever = score(&r, &p2);
    show("lever arm ignored", &s_lever);
    assert!(s_lever.share > 0.99);
    assert!(
        s_lever.surface_rms > 1.5 * s.surface_rms,
        "{s_lever:?} vs {s:?}"
    );

    // the LiDAR's 3.2 ms UDP delay alone: 3.4 mrad in the turns
    let mut no_lidar_delay = settings(&r);
    no_lidar_delay.sync.lidar_line_delay_us = 0.0;
    let (p4, _) = georef(&r, &no_lidar_delay);
    let s_ld = score(&r, &p4);
    show("LiDAR line delay ignored", &s_ld);
    assert!(s_ld.share > 0.99);
    assert!(
        s_ld.turn_point_rms > 2.0 * s.turn_point_rms,
        "{s_ld:?} vs {s:?}"
    );
    assert!(s_ld.surface_rms > 1.5 * s.surface_rms, "{s_ld:?} vs {s:?}");

    // both delays: the net 1.8 ms, √(13.5² + 19²) mm expected in the turns
    let mut no_delay = settings(&r);
    no_delay.sync.imu_line_delay_us = 0.0;
    no_delay.sync.lidar_line_delay_us = 0.0;
    let (p3, _) = georef(&r, &no_delay);
    let s_delay = score(&r, &p3);
    show("line delays ignored", &s_delay);
    assert!(s_delay.share > 0.99);
    let net_us = (r.lidar_delay_s - r.imu_delay_s) * 1e6;
    assert!(
        (s_delay.time_offset_us[0] - net_us).abs() < 50.0,
        "{s_delay:?}, net delay {net_us} µs"
    );
    assert!(
        s_delay.turn_point_rms > 1.3 * s.turn_point_rms,
        "{s_delay:?} vs {s:?}"
    );
    assert!(
        s_delay.point_rms > 1.1 * s.point_rms,
        "{s_delay:?} vs {s:?}"
    );
}

#[test]
fn sim_accuracy_and_what_ignoring_the_lever_arm_or_the_line_delays_costs() {
    // fixed RTK from 2 s, straight to 8 s, then 90° turns at 60°/s (left, right, …) with 3 s
    // straights between them
    accuracy(30.0, 8.0);
}

/// A 12° heading misalignment, none configured: the estimate after 20 m of straight driving is
/// within 0.5°, and the cloud with it is as accurate as with the true value.
fn misalignment(duration: f64) {
    let r = simulate(scenario(), duration, 16.0, 12);
    assert!((r.truth_misalignment - 12.0).abs() < 1e-9);
    let mut s = settings(&r);
    s.georef.misalignment.heading_deg = None;
    // after 20 m of straight driving with fixed RTK (fixed from 2 s on), plus the latency buffer
    let (_, early) = georef_until(&r, &s, 2.0 + 20.0 / 1.5 + 0.5);
    eprintln!("after 20 m: {:?}", early.misalignment);
    let early_deg = early
        .misalignment
        .applied_deg
        .expect("an estimate after 20 m");
    assert!(
        (early_deg - r.truth_misalignment).abs() < 0.5,
        "{early_deg} vs {}",
        r.truth_misalignment
    );
    let (pts, sum) = georef(&r, &s);
    let m = sum.misalignment;
    eprintln!("whole drive: {m:?}");
    let applied = m.applied_deg.expect("applied");
    assert!((applied - r.truth_misalignment).abs() < 0.5, "{applied}");
    let live = score(&r, &pts);
    show("estimated live", &live);
    // offline: the estimate applied to the whole drive is as good as the truth
    let mut s2 = s.clone();
    s2.georef.misalignment.heading_deg = Some(applied);
    let (est_pts, _) = georef(&r, &s2);
    let (true_pts, _) = georef(&r, &settings(&r));
    let est = score(&r, &est_pts);
    let truth = score(&r, &true_pts);
    show("estimate applied", &est);
    show("true value", &truth);
    assert!(live.share > 0.99 && est.share > 0.99 && truth.share > 0.99);
    assert!(truth.surface_rms <= 1.5 * r.range_sigma, "{truth:?}");
    assert_eq!(
        live.wrong + est.wrong + truth.wrong,
        0,
        "{live:?} {est:?} {truth:?}"
    );
    assert!(
        est.surface_rms < truth.surface_rms * 1.1 + 0.002,
        "{est:?} vs {truth:?}"
    );
    assert!(
        live.surface_rms < truth.surface_rms * 1.1 + 0.002,
        "{live:?} vs {truth:?}"
    );
}

#[test]
fn sim_misalignment_estimated_within_half_a_degree() {
    // 16 s straight (fixed RTK from 2 s), then turns
    misalignment(30.0);
}

/// Float RTK, an IMU dropout, duplicated (hence reordered) packets and a LiDAR clock reset:
/// no wrong point comes out and every drop is counted by reason. `k` scales the timeline.
fn faults(k: f64) {
    let mut sc = scenario();
    sc.sensors.rtk_schedule = vec![
        RtkSegment {
            start_s: 0.0,
            mode: RtkMode::Fixed,
        },
        RtkSegment {
            start_s: 12.0 * k,
            mode: RtkMode::Float,
        },
        RtkSegment {
            start_s: 15.0 * k,
            mode: RtkMode::Fixed,
        },
    ];
    let (gap0, gap1) = (18.0 * k, 18.0 * k + 0.5);
    sc.transport.dropouts = vec![Dropout {
        sensor: SensorKind::Imu,
        start_s: gap0,
        end_s: gap1,
    }];
    sc.transport.udp_duplication = 0.01;
    let reset = 22.0 * k;
    sc.transport.lidar_clock_reset_s = Some(reset);
    let r = simulate(sc, 28.0 * k, 8.0 * k, 13);
    let (pts, sum) = georef(&r, &settings(&r));
    let s = score(&r, &pts);
    show("faults", &s);
    eprintln!("{:?} {:?} {:?}", sum.dropped, sum.clock_events, sum.clocks);
    // no wrong point: every output point is a simulator return, on its true surface
    assert!(s.share > 0.99, "{s:?}");
    assert_eq!(s.wrong, 0, "{s:?}");
    assert!(s.surface_rms <= 1.5 * r.range_sigma, "{s:?}");
    // nothing from the float-RTK period or the IMU dropout
    let sim_t = |p: &CloudPoint| p.time - (-315_964_800.0 + 18.0) - r.sim_start_unix;
    let in_float = pts
        .iter()
        .filter(|p| (12.0 * k..15.0 * k).contains(&sim_t(p)))
        .count();
    let in_gap = pts
        .iter()
        .filter(|p| (gap0..gap1).contains(&sim_t(p)))
        .count();
    assert_eq!((in_float, in_gap), (0, 0));
    // and after the clock reset the points keep coming (correctly placed: matched above)
    assert!(pts.iter().filter(|p| sim_t(p) > reset + 1.0).count() > 50_000);
    assert_eq!(sum.points_in, sum.points_out + sum.dropped.total());
    assert_eq!(sum.points_out as usize, pts.len());
    assert!(sum.dropped.count("float_rtk") > 0);
    assert!(sum.dropped.count("imu_gap") > 0);
    assert!(sum.dropped.count("duplicate_packet") > 0);
    assert!(sum.clocks[0].jumps >= 1, "{:?}", sum.clocks);
}

#[test]
fn sim_faults_are_dropped_and_counted() {
    faults(1.0);
}
