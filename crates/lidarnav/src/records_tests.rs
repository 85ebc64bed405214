//! Every record kind the decoders can produce serialises, as JSON lines and as CSV rows, for
//! any values (non-finite floats, any text in NMEA sentences, every MIP field and SBP
//! record variant): `decode -o x.jsonl` once panicked on the real MIP capture.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use super::*;
use crate::acquire::Item;
use lidarnav_core::{FixMode, HostTime, ReturnType};
use lidarnav_mip::{Euler, FilterStatus, GpsTimestamp, MipPacket};
use lidarnav_sbp::{BaselineNed, Generation, GpsTime, PosLlh, SbpMessage, UtcTime};
use lidarnav_velodyne::{PacketInfo, Point, PositionPacket, PpsStatus, ReturnMode};
use proptest::prelude::*;

fn f32_any() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -1e6f32..1e6,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => any::<f32>(),
    ]
}
fn f64_any() -> impl Strategy<Value = f64> {
    prop_oneof![4 => -1e9f64..1e9, 1 => Just(f64::NAN), 1 => any::<f64>()]
}
fn v3() -> impl Strategy<Value = [f32; 3]> {
    [f32_any(), f32_any(), f32_any()]
}
fn gps() -> impl Strategy<Value = GpsTimestamp> {
    (f64_any(), any::<u16>(), any::<u16>()).prop_map(|(tow_s, week, flags)| GpsTimestamp {
        tow_s,
        week,
        flags,
    })
}
fn euler() -> impl Strategy<Value = Euler> {
    (v3(), any::<u16>()).prop_map(|(v, valid)| Euler {
        roll: v[0],
        pitch: v[1],
        yaw: v[2],
        valid,
    })
}
fn status() -> impl Strategy<Value = FilterStatus> {
    (any::<u16>(), any::<u16>(), any::<u16>()).prop_map(|(a, b, c)| FilterStatus {
        filter_state: a,
        dynamics_mode: b,
        status_flags: c,
    })
}

/// Every variant of `MipField`.
fn field() -> impl Strategy<Value = MipField> {
    prop_oneof![
        v3().prop_map(MipField::ScaledAccel),
        v3().prop_map(MipField::ScaledGyro),
        v3().prop_map(MipField::ScaledMag),
        v3().prop_map(MipField::DeltaTheta),
        v3().prop_map(MipField::DeltaVelocity),
        v3().prop_map(MipField::CompEuler),
        gps().prop_map(MipField::GpsCorrelationTimestamp),
        ([f32_any(), f32_any(), f32_any(), f32_any()], any::<u16>())
            .prop_map(|(q, valid)| MipField::FilterQuaternion { q, valid }),
        euler().prop_map(MipField::FilterEuler),
        status().prop_map(MipField::FilterStatus),
        gps().prop_map(MipField::FilterGpsTimestamp),
        any::<u8>().prop_map(MipField::EventSource),
        any::<u32>().prop_map(MipField::Ticks),
        gps().prop_map(MipField::SharedGpsTimestamp),
        f64_any().prop_map(MipField::DeltaTime),
        any::<u64>().prop_map(MipField::ReferenceTime),
        any::<u64>().prop_map(MipField::ReferenceTimeDelta),
        (any::<u64>(), any::<u16>()).prop_map(|(ns, valid)| MipField::ExternalTime { ns, valid }),
        (any::<u64>(), any::<u16>())
            .prop_map(|(dt_ns, valid)| MipField::ExternalTimeDelta { dt_ns, valid }),
        (any::<u8>(), proptest::collection::vec(any::<u8>(), 0..20))
            .prop_map(|(descriptor, data)| MipField::Raw { descriptor, data }),
    ]
}
fn fields() -> impl Strategy<Value = Vec<MipField>> {
    proptest::collection::vec(field(), 0..6)
}

/// Every `MipRecord` variant, every optional quantity present or not.
fn mip_record() -> impl Strategy<Value = MipRecord> {
    let imu = (
        (
            proptest::option::of(any::<u64>()),
            proptest::option::of(any::<u64>()),
            proptest::option::of(gps()),
            proptest::option::of(gps()),
        ),
        proptest::collection::vec(proptest::option::of(v3()), 6),
        fields(),
    )
        .prop_map(|((rt, rtd, sg, g), v, extra)| {
            MipRecord::Imu(ImuSample {
                reference_time_ns: rt,
                reference_time_delta_ns: rtd,
                shared_gps_time: sg,
                gps_time: g,
                accel_g: v[0],
                gyro_rad_s: v[1],
                mag_gauss: v[2],
                delta_theta_rad: v[3],
                delta_velocity_g_s: v[4],
                comp_euler_rad: v[5],
                extra,
            })
        });
    let att = (
        (
            proptest::option::of(any::<u64>()),
            proptest::option::of(any::<u64>()),
            proptest::option::of(gps()),
            proptest::option::of(gps()),
        ),
        proptest::option::of(status()),
        proptest::option::of(euler()),
        proptest::option::of(([f32_any(), f32_any(), f32_any(), f32_any()], any::<u16>())),
    )
        .prop_map(|((rt, rtd, sg, g), st, e, q)| {
            MipRecord::Attitude(AttitudeSample {
                reference_time_ns: rt,
                reference_time_delta_ns: rtd,
                shared_gps_time: sg,
                gps_time: g,
                status: st,
                euler: e,
                quaternion: q,
                extra: vec![MipField::Ticks(7), MipField::ReferenceTime(1)],
            })
        });
    let other = (any::<u8>(), fields()).prop_map(|(descriptor_set, fields)| MipRecord::Other {
        descriptor_set,
        fields,
    });
    prop_oneof![imu, att, other]
}

fn fix() -> impl Strategy<Value = FixMode> {
    prop_oneof![
        Just(FixMode::Invalid),
        Just(FixMode::Spp),
        Just(FixMode::Dgnss),
        Just(FixMode::Sbas),
        Just(FixMode::DeadReckoning),
        Just(FixMode::FloatRtk),
        Just(FixMode::FixedRtk),
    ]
}
fn generation() -> impl Strategy<Value = Generation> {
    prop_oneof![Just(Generation::Current), Just(Generation::DepA)]
}

/// Every `SbpRecord` variant.
fn sbp_record() -> impl Strategy<Value = SbpRecord> {
    let nums = || (f64_any(), f64_any(), f64_any(), f64_any(), f64_any());
    let pos = (
        generation(),
        any::<u16>(),
        any::<u32>(),
        nums(),
        any::<u8>(),
        any::<u8>(),
        fix(),
    )
        .prop_map(
            |(generation, sender, tow_ms, (a, b, c, d, e), n_sats, flags, fix)| {
                SbpRecord::PosLlh(PosLlh {
                    generation,
                    sender,
                    tow_ms,
                    lat_deg: a,
                    lon_deg: b,
                    height_m: c,
                    h_acc_m: d,
                    v_acc_m: e,
                    n_sats,
                    flags,
                    fix,
                })
            },
        );
    let base = (
        generation(),
        any::<u16>(),
        any::<u32>(),
        nums(),
        any::<u8>(),
        any::<u8>(),
        fix(),
    )
        .prop_map(
            |(generation, sender, tow_ms, (a, b, c, d, e), n_sats, flags, fix)| {
                SbpRecord::BaselineNed(BaselineNed {
                    generation,
                    sender,
                    tow_ms,
                    n_m: a,
                    e_m: b,
                    d_m: c,
                    h_acc_m: d,
                    v_acc_m: e,
                    n_sats,
                    flags,
                    fix,
                })
            },
        );
    let gt = (
        generation(),
        any::<u16>(),
        any::<u16>(),
        any::<u32>(),
        any::<i32>(),
        any::<u8>(),
    )
        .prop_map(|(generation, sender, week, tow_ms, ns_residual, flags)| {
            SbpRecord::GpsTime(GpsTime {
                generation,
                sender,
                week,
                tow_ms,
                ns_residual,
                flags,
            })
        });
    let utc = (
        any::<u16>(),
        any::<u8>(),
        any::<u32>(),
        any::<u16>(),
        any::<[u8; 5]>(),
        any::<u32>(),
    )
        .prop_map(|(sender, flags, tow_ms, year, b, ns)| {
            SbpRecord::UtcTime(UtcTime {
                sender,
                flags,
                tow_ms,
                year,
                month: b[0],
                day: b[1],
                hours: b[2],
                minutes: b[3],
                seconds: b[4],
                ns,
            })
        });
    let other = (any::<u16>(), any::<u16>(), any::<u8>()).prop_map(|(msg_type, sender, len)| {
        SbpRecord::Other {
            msg_type,
            sender,
            len,
        }
    });
    prop_oneof![pos, base, gt, utc, other]
}

fn point() -> impl Strategy<Value = Point> {
    (
        v3(),
        f32_any(),
        f32_any(),
        f64_any(),
        any::<[u8; 3]>(),
        prop_oneof![
            Just(ReturnType::Strongest),
            Just(ReturnType::Last),
            Just(ReturnType::Both)
        ],
    )
        .prop_map(|(v, distance, azimuth, time, b, return_type)| Point {
            x: v[0],
            y: v[1],
            z: v[2],
            distance,
            azimuth,
            time,
            intensity: b[0],
            ring: b[1],
            laser_id: b[2],
            return_type,
        })
}

fn pps() -> impl Strategy<Value = PpsStatus> {
    prop_oneof![
        Just(PpsStatus::Absent),
        Just(PpsStatus::Synchronizing),
        Just(PpsStatus::Locked),
        Just(PpsStatus::Error)
    ]
}

fn host() -> impl Strategy<Value = Option<HostTime>> {
    proptest::option::of(any::<i64>().prop_map(HostTime))
}

fn info(points: usize) -> PacketInfo {
    PacketInfo {
        toh_us: 0,
        return_mode: ReturnMode::Strongest,
        model: 0x22,
        points,
        no_return: 0,
        out_of_range: 0,
        rate_deg_per_s: 3600.0,
        rate_measured: true,
    }
}

/// Splits a CSV row into fields the way a CSV reader does (quotes, doubled quotes).
fn csv_fields(row: &str) -> Vec<String> {
    let mut out = vec![String::new()];
    let mut quoted = false;
    let mut chars = row.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', false) => quoted = true,
            ('"', true) if chars.peek() == Some(&'"') => {
                chars.next();
                out.last_mut().unwrap().push('"');
            }
            ('"', true) => quoted = false,
            (',', false) => out.push(String::new()),
            (c, _) => out.last_mut().unwrap().push(c),
        }
    }
    out
}

/// Writes every record of `item` both ways and checks what came out.
fn check(item: &Item<'_>) -> Result<usize, TestCaseError> {
    let mut n = 0;
    let mut res = Ok(());
    for_each_record(item, &mut |r| {
        n += 1;
        let mut json = Vec::new();
        r.write_json(&mut json)?;
        let mut csv = Vec::new();
        r.write_csv(&mut csv)?;
        let one = || -> Result<(), TestCaseError> {
            let text = String::from_utf8(json.clone()).unwrap();
            prop_assert!(text.ends_with('\n'));
            prop_assert_eq!(text.matches('\n').count(), 1, "one line: {}", text);
            let v: serde_json::Value = serde_json::from_str(&text).unwrap();
            let ty = v["type"].as_str().unwrap_or_default().to_string();
            let want = match r.kind() {
                Kind::Point => "point",
                Kind::Position => "position",
                Kind::Imu => "imu",
                Kind::Attitude => "attitude",
                Kind::Mip => "mip",
                Kind::Gnss => "gnss",
            };
            prop_assert_eq!(ty, want);
            let row = String::from_utf8(csv.clone()).unwrap();
            let row = row.strip_suffix('\n').unwrap_or(&row);
            let cols = r.kind().csv_header().split(',').count();
            prop_assert_eq!(csv_fields(row).len(), cols, "CSV row {}", row);
            if let Record::Position { nmea, .. } = &r {
                prop_assert_eq!(&csv_fields(row)[3], nmea);
            }
            Ok(())
        };
        if let Err(e) = one() {
            res = Err(e);
        }
        Ok(())
    })
    .map_err(|e| TestCaseError::fail(format!("{e:#}")))?;
    res.map(|()| n)
}

proptest! {
    #[test]
    fn every_mip_record_serialises(h in host(), offset in any::<u64>(), set in any::<u8>(), record in mip_record()) {
        let packet = MipPacket { offset, descriptor_set: set, checksum: 0, record };
        prop_assert_eq!(check(&Item::Mip { host: h, packet })?, 1);
    }

    #[test]
    fn every_sbp_record_serialises(h in host(), offset in any::<u64>(), t in any::<u16>(), record in sbp_record()) {
        let message = SbpMessage { offset, msg_type: t, sender: 1, crc: 0, record };
        prop_assert_eq!(check(&Item::Sbp { host: h, message })?, 1);
    }

    #[test]
    fn points_and_position_packets_serialise(
        h in host(),
        points in proptest::collection::vec(point(), 0..20),
        toh_us in any::<u32>(),
        pps in pps(),
        nmea in ".{0,80}",
    ) {
        let n = check(&Item::Lidar { host: h, info: info(points.len()), points: &points })?;
        prop_assert_eq!(n, points.len());
        let packet = PositionPacket { toh_us, pps, nmea };
        prop_assert_eq!(check(&Item::Position { host: h, packet })?, 1);
    }
}
