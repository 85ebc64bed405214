//! Every byte stream the simulator emits decodes with the project's decoders, and what they
//! decode agrees with the ground truth.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use common::*;
use lidarnav_core::{DVec3, EnuFrame, FixMode};
use lidarnav_mip::{MipParser, MipRecord};
use lidarnav_sbp::{SbpParser, SbpRecord};
use lidarnav_sim::scenario::{ReturnMode, RtkMode, RtkSegment};
use lidarnav_sim::truth::PoseTrack;
use lidarnav_sim::Channel;
use lidarnav_velodyne::{decode_position_packet, Decoder, DecoderConfig, ReturnType};

#[test]
fn lidar_packets_decode_and_match_labels() {
    let sc = scenario("benches");
    let (outs, stats) = run(&sc, 1.0, 3);
    let data = raw(&outs, Channel::LidarData);
    let labels = json(&outs, Channel::TruthLabels);
    assert_eq!(data.len() as u64, stats.lidar_data_packets);
    // 10 Hz strongest: 754 packets per second
    assert!((740..=760).contains(&data.len()), "{}", data.len());
    assert_eq!(labels.len(), data.len());
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut total = 0;
    let mut ground = 0;
    for (pkt, lab) in data.iter().zip(&labels) {
        let mut pts = Vec::new();
        let info = dec.decode(pkt, 0.0, &mut pts).unwrap();
        assert_eq!(info.toh_us as u64, lab["toh_us"].as_u64().unwrap());
        let ids: Vec<i64> = lab["ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap())
            .collect();
        assert_eq!(ids.len(), 384);
        let hits = ids.iter().filter(|i| **i >= 0).count();
        assert_eq!(info.points, hits, "points vs labelled returns");
        total += hits;
        ground += ids.iter().filter(|i| **i == 0).count();
    }
    assert_eq!(total as u64, stats.lidar_returns);
    assert!(ground > total / 4, "ground {ground} of {total}");
    let pos = raw(&outs, Channel::LidarPosition);
    assert!(!pos.is_empty());
    let mut last = 0;
    for p in &pos {
        let pp = decode_position_packet(p).unwrap();
        assert!(pp.toh_us >= last);
        last = pp.toh_us;
    }
    // about 145 position packets per second, as the real sensor
    assert!((100..=200).contains(&pos.len()), "{}", pos.len());
}

#[test]
fn dual_return_packets_decode() {
    let mut sc = scenario("park");
    sc.sensors.lidar_return_mode = ReturnMode::Dual;
    let (outs, _) = run(&sc, 0.3, 5);
    let data = raw(&outs, Channel::LidarData);
    // dual mode: twice the packet rate
    assert!((440..=470).contains(&data.len()), "{}", data.len());
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut pts = Vec::new();
    for p in &data {
        dec.decode(p, 0.0, &mut pts).unwrap();
    }
    let both = pts
        .iter()
        .filter(|p| p.return_type == ReturnType::Both)
        .count();
    let last = pts
        .iter()
        .filter(|p| p.return_type == ReturnType::Last)
        .count();
    assert!(both > pts.len() / 2, "{both} of {}", pts.len());
    assert!(last > 0, "edges must give separate last returns");
}

#[test]
fn mip_stream_decodes_and_matches_truth() {
    let sc = scenario("square");
    let (outs, stats) = run(&sc, 2.0, 7);
    let reads = raw(&outs, Channel::ImuSerial);
    // reads split and join packets: some reads do not start at a packet
    assert!(reads.iter().any(|r| r[0] != 0x75));
    let mut p = MipParser::new();
    let mut imu = 0;
    let mut att = Vec::new();
    for r in &reads {
        p.push(r);
        while let Some(pk) = p.next_packet() {
            match pk.record {
                MipRecord::Imu(s) => {
                    imu += 1;
                    let a = s.accel_g.unwrap();
                    // at rest or slow: about −1 g on the FRD z axis
                    assert!((a[2] + 1.0).abs() < 0.2, "{a:?}");
                    assert!(s.gps_time.is_some());
                }
                MipRecord::Attitude(a) => att.push(a),
                MipRecord::Other { .. } => panic!("unexpected packet"),
            }
        }
    }
    p.finish();
    assert!(p.skips().is_empty(), "{:?}", p.skips());
    assert_eq!(imu + att.len() as u64, stats.imu_packets);
    assert_eq!(imu, 200);
    // heading: NED yaw = 90° − ENU yaw + misalignment, within the filter noise
    let track = PoseTrack::from_outputs(&outs);
    let mis = sc.sensors.imu_heading_misalignment_deg;
    let mut worst: f64 = 0.0;
    for (i, a) in att.iter().enumerate() {
        let t = i as f64 / 100.0;
        let Some(pose) = track.at(t.max(0.01)) else {
            continue;
        };
        let (_, _, yaw_enu) = pose.rpy();
        let e = a.euler.unwrap();
        let want = (90.0 - yaw_enu.to_degrees() + mis).to_radians();
        let d = lidarnav_core::geom::wrap_angle(e.yaw as f64 - want).to_degrees();
        worst = worst.max(d.abs());
    }
    assert!(
        worst < 4.0 * sc.sensors.imu_heading_sigma_deg + 1.0,
        "{worst}"
    );
}

#[test]
fn sbp_stream_decodes_and_matches_truth() {
    let mut sc = scenario("square");
    sc.sensors.rtk_schedule = vec![
        RtkSegment {
            start_s: 0.0,
            mode: RtkMode::Fixed,
        },
        RtkSegment {
            start_s: 1.0,
            mode: RtkMode::Float,
        },
        RtkSegment {
            start_s: 2.0,
            mode: RtkMode::Spp,
        },
    ];
    let (outs, stats) = run(&sc, 3.0, 9);
    let reads = raw(&outs, Channel::GnssSerial);
    let mut p = SbpParser::new();
    let mut n = 0;
    let mut fixes = Vec::new();
    let track = PoseTrack::from_outputs(&outs);
    let enu = EnuFrame::new(sc.origin);
    let lever = DVec3::from_array(sc.rover.mounts.antenna_xyz);
    let base = DVec3::from_array(sc.base_station_enu);
    let mut epoch = 0usize;
    for r in &reads {
        p.push(r);
        while let Some(m) = p.next_message() {
            n += 1;
            let t = epoch as f64 / 10.0;
            let truth = track
                .at(t.max(0.01))
                .map(|pose| pose.transform_point(lever));
            match m.record {
                SbpRecord::GpsTime(g) => {
                    assert!(g.is_valid());
                    epoch = fixes.len();
                }
                SbpRecord::PosLlh(pl) => {
                    fixes.push(pl.fix);
                    let e = enu.to_enu(&lidarnav_core::Llh::new(
                        pl.lat_deg,
                        pl.lon_deg,
                        pl.height_m,
                    ));
                    let err = (DVec3::from_array(e) - truth.unwrap()).length();
                    let tol = match pl.fix {
                        FixMode::FixedRtk => 0.06,
                        FixMode::FloatRtk => 0.8,
                        _ => 10.0,
                    };
                    assert!(err < tol, "{:?} error {err}", pl.fix);
                }
                SbpRecord::BaselineNed(b) => {
                    let bl = DVec3::new(b.e_m, b.n_m, -b.d_m) + base;
                    let err = (bl - truth.unwrap()).length();
                    assert!(matches!(b.fix, FixMode::FixedRtk | FixMode::FloatRtk));
                    if b.fix == FixMode::FixedRtk {
                        assert!(err < 0.06, "baseline error {err}");
                    }
                }
                SbpRecord::UtcTime(u) => assert_eq!(u.year, 2026),
                SbpRecord::Other { .. } => panic!("unexpected message"),
            }
        }
    }
    assert_eq!(n, stats.sbp_frames);
    assert_eq!(fixes.len(), 30);
    assert_eq!(fixes[5], FixMode::FixedRtk);
    assert_eq!(fixes[15], FixMode::FloatRtk);
    assert_eq!(fixes[25], FixMode::Spp);
}
