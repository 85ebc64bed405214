//! Encode → decode round trips of every record type, and encoder errors.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lidarnav_core::FixMode;
use lidarnav_sbp::{
    baseline_ned_fix, pos_llh_fix, BaselineNed, EncodeError, Generation, GpsTime, PosLlh,
    SbpParser, SbpRecord, UtcTime,
};
use proptest::prelude::*;

fn decode_one(bytes: &[u8]) -> SbpRecord {
    let mut p = SbpParser::new();
    let mut v = p.push_and_collect(bytes);
    assert_eq!(v.len(), 1, "{:?}", p.skips());
    assert!(p.skips().is_empty());
    v.remove(0).record
}

fn generation() -> impl Strategy<Value = Generation> {
    prop_oneof![Just(Generation::Current), Just(Generation::DepA)]
}

proptest! {
    #[test]
    fn pos_llh_round_trip(gen in generation(), sender: u16, tow: u32, lat in -90.0f64..90.0,
                          lon in -180.0f64..180.0, h in -1e4f64..1e5, ha: u16, va: u16,
                          n_sats: u8, flags: u8) {
        let r = PosLlh { generation: gen, sender, tow_ms: tow, lat_deg: lat, lon_deg: lon,
                         height_m: h, h_acc_m: f64::from(ha) / 1000.0,
                         v_acc_m: f64::from(va) / 1000.0, n_sats, flags,
                         fix: pos_llh_fix(gen, flags) };
        prop_assert_eq!(decode_one(&r.encode().unwrap()), SbpRecord::PosLlh(r));
    }

    #[test]
    fn baseline_ned_round_trip(gen in generation(), sender: u16, tow: u32, n: i32, e: i32, d: i32,
                               ha: u16, va: u16, n_sats: u8, flags: u8) {
        let r = BaselineNed { generation: gen, sender, tow_ms: tow,
                              n_m: f64::from(n) / 1000.0, e_m: f64::from(e) / 1000.0,
                              d_m: f64::from(d) / 1000.0, h_acc_m: f64::from(ha) / 1000.0,
                              v_acc_m: f64::from(va) / 1000.0, n_sats, flags,
                              fix: baseline_ned_fix(gen, flags) };
        prop_assert_eq!(decode_one(&r.encode().unwrap()), SbpRecord::BaselineNed(r));
    }

    #[test]
    fn gps_time_round_trip(gen in generation(), sender: u16, week: u16, tow: u32,
                           ns in -500_000i32..500_000, flags: u8) {
        let r = GpsTime { generation: gen, sender, week, tow_ms: tow, ns_residual: ns, flags };
        prop_assert_eq!(decode_one(&r.encode().unwrap()), SbpRecord::GpsTime(r));
    }

    #[test]
    fn utc_time_round_trip(sender: u16, flags: u8, tow: u32, year: u16, month: u8, day: u8,
                           hours: u8, minutes: u8, seconds: u8, ns: u32) {
        let r = UtcTime { sender, flags, tow_ms: tow, year, month, day, hours, minutes, seconds, ns };
        prop_assert_eq!(decode_one(&r.encode().unwrap()), SbpRecord::UtcTime(r));
    }

    #[test]
    fn new_encodes_the_fix_it_is_given(gen in generation(), fix_i in 0usize..7) {
        let fixes = [FixMode::Invalid, FixMode::Spp, FixMode::Dgnss, FixMode::Sbas,
                     FixMode::DeadReckoning, FixMode::FloatRtk, FixMode::FixedRtk];
        let fix = fixes[fix_i];
        match PosLlh::new(gen, 1, 2, 3.0, 4.0, 5.0, 0.0, 0.0, 6, fix) {
            Ok(p) => {
                prop_assert_eq!(pos_llh_fix(gen, p.flags), fix);
                prop_assert_eq!(decode_one(&p.encode().unwrap()).fix(), Some(fix));
            }
            // DepA has codes for SPP, fixed and float RTK only.
            Err(EncodeError::FixNotEncodable { .. }) => prop_assert!(
                gen == Generation::DepA && !matches!(fix, FixMode::Spp | FixMode::FixedRtk | FixMode::FloatRtk)),
            Err(e) => prop_assert!(false, "{e}"),
        }
    }
}

#[test]
fn encoder_refuses_what_the_wire_cannot_hold() {
    let b = BaselineNed::new(
        Generation::Current,
        1,
        0,
        3e6,
        0.0,
        0.0,
        0.0,
        0.0,
        5,
        FixMode::FixedRtk,
    )
    .unwrap();
    assert!(matches!(
        b.encode(),
        Err(EncodeError::OutOfRange { field: "n", .. })
    ));
    let mut p = PosLlh::new(
        Generation::Current,
        1,
        0,
        1.0,
        2.0,
        3.0,
        70.0,
        0.0,
        5,
        FixMode::Spp,
    )
    .unwrap();
    assert!(matches!(
        p.encode(),
        Err(EncodeError::OutOfRange {
            field: "h_accuracy",
            ..
        })
    ));
    p.h_acc_m = f64::NAN;
    assert!(p.encode().is_err());
    p.h_acc_m = 0.0;
    p.fix = FixMode::FixedRtk; // flags still say SPP
    assert!(matches!(
        p.encode(),
        Err(EncodeError::InconsistentFix { .. })
    ));
}

#[test]
fn gps_seconds_of_week_and_tow() {
    // GPS week 2098, 271 497.8 s of week (the roundtrip log's first GpsTime).
    let t = GpsTime {
        generation: Generation::Current,
        sender: 0,
        week: 2098,
        tow_ms: 271_497_800,
        ns_residual: 250,
        flags: 1,
    };
    assert_eq!(t.gps_seconds(), 2098.0 * 604_800.0 + 271_497.8 + 250e-9);
    assert!(t.is_valid());
    assert!(!GpsTime { flags: 0, ..t }.is_valid());
}
