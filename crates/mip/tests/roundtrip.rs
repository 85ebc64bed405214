//! Encode → decode round trips of IMU and filter packets, and encoder errors.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lidarnav_mip::{
    build_packet, encode_packet, AttitudeSample, EncodeError, Euler, FilterStatus, GpsTimestamp,
    ImuSample, MipField, MipParser, MipRecord,
};
use proptest::prelude::*;

fn decode_one(bytes: &[u8]) -> MipRecord {
    let mut p = MipParser::new();
    let mut v = p.push_and_collect(bytes);
    assert_eq!(v.len(), 1, "{:?}", p.skips());
    assert!(p.skips().is_empty(), "{:?}", p.skips());
    v.remove(0).record
}

/// Finite f32s (NaN never compares equal).
fn f() -> impl Strategy<Value = f32> {
    prop::num::f32::NORMAL | prop::num::f32::ZERO | prop::num::f32::SUBNORMAL
}
fn v3() -> impl Strategy<Value = [f32; 3]> {
    [f(), f(), f()]
}
fn gps() -> impl Strategy<Value = GpsTimestamp> {
    (0.0f64..604_800.0, any::<u16>(), any::<u16>()).prop_map(|(tow_s, week, flags)| GpsTimestamp {
        tow_s,
        week,
        flags,
    })
}

fn imu() -> impl Strategy<Value = ImuSample> {
    (
        proptest::option::of(any::<u64>()),
        proptest::option::of(any::<u64>()),
        proptest::option::of(gps()),
        proptest::option::of(gps()),
        proptest::option::of(v3()),
        proptest::option::of(v3()),
        proptest::option::of(v3()),
        proptest::option::of(v3()),
        proptest::option::of(v3()),
        proptest::option::of(v3()),
    )
        .prop_map(|(rt, rtd, sg, g, a, w, m, dt, dv, ce)| ImuSample {
            reference_time_ns: rt,
            reference_time_delta_ns: rtd,
            shared_gps_time: sg,
            gps_time: g,
            accel_g: a,
            gyro_rad_s: w,
            mag_gauss: m,
            delta_theta_rad: dt,
            delta_velocity_g_s: dv,
            comp_euler_rad: ce,
            extra: Vec::new(),
        })
}

fn attitude() -> impl Strategy<Value = AttitudeSample> {
    (
        proptest::option::of(any::<u64>()),
        proptest::option::of(gps()),
        proptest::option::of((any::<u16>(), any::<u16>(), any::<u16>())),
        proptest::option::of((v3(), any::<u16>())),
        proptest::option::of(([f(), f(), f(), f()], any::<u16>())),
    )
        .prop_map(|(rt, g, st, e, q)| AttitudeSample {
            reference_time_ns: rt,
            gps_time: g,
            status: st.map(|(a, b, c)| FilterStatus {
                filter_state: a,
                dynamics_mode: b,
                status_flags: c,
            }),
            euler: e.map(|(v, valid)| Euler {
                roll: v[0],
                pitch: v[1],
                yaw: v[2],
                valid,
            }),
            quaternion: q,
            ..Default::default()
        })
}

/// Every variant of [`MipField`], any values (floats finite so that equality holds).
fn field() -> impl Strategy<Value = MipField> {
    let euler = (v3(), any::<u16>()).prop_map(|(v, valid)| Euler {
        roll: v[0],
        pitch: v[1],
        yaw: v[2],
        valid,
    });
    let status = (any::<u16>(), any::<u16>(), any::<u16>()).prop_map(|(a, b, c)| FilterStatus {
        filter_state: a,
        dynamics_mode: b,
        status_flags: c,
    });
    prop_oneof![
        v3().prop_map(MipField::ScaledAccel),
        v3().prop_map(MipField::ScaledGyro),
        v3().prop_map(MipField::ScaledMag),
        v3().prop_map(MipField::DeltaTheta),
        v3().prop_map(MipField::DeltaVelocity),
        v3().prop_map(MipField::CompEuler),
        gps().prop_map(MipField::GpsCorrelationTimestamp),
        ([f(), f(), f(), f()], any::<u16>())
            .prop_map(|(q, valid)| MipField::FilterQuaternion { q, valid }),
        euler.prop_map(MipField::FilterEuler),
        status.prop_map(MipField::FilterStatus),
        gps().prop_map(MipField::FilterGpsTimestamp),
        any::<u8>().prop_map(MipField::EventSource),
        any::<u32>().prop_map(MipField::Ticks),
        gps().prop_map(MipField::SharedGpsTimestamp),
        (-1e9f64..1e9).prop_map(MipField::DeltaTime),
        any::<u64>().prop_map(MipField::ReferenceTime),
        any::<u64>().prop_map(MipField::ReferenceTimeDelta),
        (any::<u64>(), any::<u16>()).prop_map(|(ns, valid)| MipField::ExternalTime { ns, valid }),
        (any::<u64>(), any::<u16>())
            .prop_map(|(dt_ns, valid)| MipField::ExternalTimeDelta { dt_ns, valid }),
        (any::<u8>(), proptest::collection::vec(any::<u8>(), 0..40))
            .prop_map(|(descriptor, data)| MipField::Raw { descriptor, data }),
    ]
}

proptest! {
    /// Every field kind serialises (JSON) and reads back equal: the `decode -o x.jsonl` path
    /// once panicked on the real capture's reference-time fields.
    #[test]
    fn every_field_serialises_and_reads_back(fields in proptest::collection::vec(field(), 0..8)) {
        let rec = MipRecord::Other { descriptor_set: 0x0C, fields };
        let text = serde_json::to_string(&rec).unwrap();
        let back: MipRecord = serde_json::from_str(&text).unwrap();
        prop_assert_eq!(back, rec);
    }

    #[test]
    fn imu_round_trip(s in imu()) {
        prop_assert_eq!(decode_one(&s.encode().unwrap()), MipRecord::Imu(s));
    }

    #[test]
    fn attitude_round_trip(s in attitude()) {
        prop_assert_eq!(decode_one(&s.encode().unwrap()), MipRecord::Attitude(s));
    }

    #[test]
    fn unknown_fields_survive_raw(d in 0x20u8..0x40, data in proptest::collection::vec(any::<u8>(), 0..100)) {
        let s = ImuSample { accel_g: Some([1.0, 2.0, 3.0]),
                            extra: vec![MipField::Raw { descriptor: d, data }], ..Default::default() };
        prop_assert_eq!(decode_one(&s.encode().unwrap()), MipRecord::Imu(s));
    }
}

#[test]
fn gps_seconds_of_a_time_stamp() {
    let g = GpsTimestamp {
        tow_s: 12.5,
        week: 2000,
        flags: 1,
    };
    assert_eq!(g.gps_seconds(), 2000.0 * 604_800.0 + 12.5);
}

#[test]
fn encoder_errors() {
    assert!(matches!(
        encode_packet(
            0x80,
            &[MipField::FilterStatus(FilterStatus {
                filter_state: 2,
                dynamics_mode: 1,
                status_flags: 0
            })]
        ),
        Err(EncodeError::WrongDescriptorSet {
            descriptor: 0x10,
            field_set: 0x82,
            packet_set: 0x80
        })
    ));
    assert!(matches!(
        encode_packet(0x0C, &[MipField::ReferenceTime(1)]),
        Err(EncodeError::SharedOutsideDataSet { .. })
    ));
    let big = vec![0u8; 254];
    assert!(matches!(
        build_packet(0x80, &[(0x30, &big)]),
        Err(EncodeError::FieldTooLong { .. })
    ));
    let f = vec![0u8; 100];
    assert!(matches!(
        build_packet(0x80, &[(0x30, &f), (0x31, &f), (0x32, &f)]),
        Err(EncodeError::PayloadTooLong { len: 306 })
    ));
}

#[test]
fn known_field_with_wrong_length_is_counted_not_decoded() {
    // An accel field with 8 instead of 12 data bytes, then a good gyro field.
    let bad = [0u8; 8];
    let good = [0u8; 12];
    let bytes = build_packet(0x80, &[(0x04, &bad), (0x05, &good)]).unwrap();
    let mut p = MipParser::new();
    let v = p.push_and_collect(&bytes);
    let MipRecord::Imu(s) = &v[0].record else {
        panic!()
    };
    assert_eq!(s.accel_g, None);
    assert_eq!(s.gyro_rad_s, Some([0.0; 3]));
    assert_eq!(p.skips().count("bad_field_length"), 1);
}

#[test]
fn fields_that_do_not_tile_the_payload_skip_the_packet() {
    // A field whose length byte (0x20) runs past the payload; checksum is right.
    let mut v = vec![0x75, 0x65, 0x80, 0x04, 0x20, 0x04, 0x00, 0x00];
    let c = lidarnav_mip::fletcher16(&v);
    v.extend_from_slice(&c.to_be_bytes());
    let mut p = MipParser::new();
    p.push(&v);
    p.finish();
    assert!(p.next_packet().is_none());
    assert_eq!(p.skips().count("bad_fields"), 1);
    // Taken for a false sync: every byte is skipped, one by one.
    assert_eq!(p.skips().count("garbage_bytes"), v.len() as u64);
}
