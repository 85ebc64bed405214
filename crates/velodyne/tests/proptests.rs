//! Encode → decode round trips (the simulator's bytes must decode to its inputs).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_core::ReturnType;
use lidarnav_velodyne::calib::{VLP16_ELEVATION_DEG, VLP16_VERTICAL_OFFSET_MM};
use lidarnav_velodyne::*;
use proptest::prelude::*;

fn channels() -> impl Strategy<Value = Vec<(u16, u8)>> {
    // raw ranges: 0 (no return) or 50..65535 (≥ 0.1 m, the default minimum range)
    prop::collection::vec(
        (prop_oneof![Just(0u16), 50u16..=65535], any::<u8>()),
        12 * 32,
    )
}

fn blocks_from(start_cdeg: u32, step_cdeg: u32, ch: &[(u16, u8)], dual: bool) -> [EncodeBlock; 12] {
    std::array::from_fn(|b| {
        let col = if dual { b / 2 } else { b } as u32;
        let az = ((start_cdeg + col * step_cdeg) % 36000) as f64 / 100.0;
        EncodeBlock {
            azimuth_deg: az,
            channels: std::array::from_fn(|c| {
                let (raw, refl) = ch[b * 32 + c];
                EncodeChannel {
                    distance_m: raw as f64 * 0.002,
                    reflectivity: refl,
                }
            }),
        }
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn single_return_round_trip(
        start in 0u32..36000, step in 20u32..80, toh in 0u32..3_600_000_000,
        last in any::<bool>(), ch in channels()
    ) {
        let blocks = blocks_from(start, step, &ch, false);
        let mode = if last { ReturnMode::Last } else { ReturnMode::Strongest };
        let bytes = encode_data_packet(&blocks, toh, mode, MODEL_VLP16).unwrap();
        let mut dec = Decoder::new(DecoderConfig::default());
        let mut pts = Vec::new();
        let hour = 1_700_000_000.0 - 1_700_000_000.0 % 3600.0;
        let info = dec.decode(&bytes, hour, &mut pts).unwrap();
        prop_assert_eq!(info.toh_us, toh);
        prop_assert_eq!(info.return_mode, mode);
        prop_assert!(info.rate_measured);
        let rate = step as f64 / 110.592; // 0.01° per µs
        let mut k = 0;
        let mut no_ret = 0;
        for b in 0..12 {
            for c in 0..32 {
                let (raw, refl) = ch[b * 32 + c];
                if raw == 0 { no_ret += 1; continue; }
                let p = &pts[k];
                k += 1;
                let laser = c % 16;
                prop_assert_eq!(p.laser_id as usize, laser);
                prop_assert_eq!(p.intensity, refl);
                prop_assert_eq!(p.return_type, if last { ReturnType::Last } else { ReturnType::Strongest });
                let r = raw as f64 * 0.002;
                prop_assert!((p.distance as f64 - r).abs() < 1e-5 * r.max(1.0));
                let t_us = 110.592 * b as f64 + 55.296 * (c / 16) as f64 + 2.304 * laser as f64;
                prop_assert!((p.time - (hour + (toh as f64 + t_us) * 1e-6)).abs() < 1e-6);
                let az = ((start + b as u32 * step) % 36000) as f64 + rate * (t_us - 110.592 * b as f64);
                let az_deg = (az / 100.0) % 360.0;
                let d = (p.azimuth as f64 - az_deg).rem_euclid(360.0);
                prop_assert!(d.min(360.0 - d) < 2e-3, "azimuth {} vs {}", p.azimuth, az_deg);
                // geometry from first principles
                let el = VLP16_ELEVATION_DEG[laser].to_radians();
                let a = az_deg.to_radians();
                let (x, y) = (r * el.cos() * a.cos(), -r * el.cos() * a.sin());
                let z = r * el.sin() + VLP16_VERTICAL_OFFSET_MM[laser] * 1e-3;
                let e = ((p.x as f64 - x).powi(2) + (p.y as f64 - y).powi(2) + (p.z as f64 - z).powi(2)).sqrt();
                prop_assert!(e < 1e-3 + r * 4e-5, "xyz error {e} at range {r}");
            }
        }
        prop_assert_eq!(k, pts.len());
        prop_assert_eq!(info.no_return, no_ret);
    }

    #[test]
    fn dual_return_round_trip(start in 0u32..36000, step in 20u32..80, ch in channels()) {
        let blocks = blocks_from(start, step, &ch, true);
        let bytes = encode_data_packet(&blocks, 123, ReturnMode::Dual, MODEL_VLP16).unwrap();
        let mut dec = Decoder::new(DecoderConfig::default());
        let mut pts = Vec::new();
        dec.decode(&bytes, 0.0, &mut pts).unwrap();
        let mut expect = Vec::new();
        for col in 0..6 {
            for c in 0..32 {
                let (l, lr) = ch[2 * col * 32 + c];
                let (s, sr) = ch[(2 * col + 1) * 32 + c];
                if l == s && l != 0 {
                    expect.push((c % 16, s, sr, ReturnType::Both));
                } else {
                    if l != 0 { expect.push((c % 16, l, lr, ReturnType::Last)); }
                    if s != 0 { expect.push((c % 16, s, sr, ReturnType::Strongest)); }
                }
            }
        }
        let got: Vec<(usize, u16, u8, ReturnType)> = pts
            .iter()
            .map(|p| (p.laser_id as usize, (p.distance as f64 / 0.002).round() as u16, p.intensity, p.return_type))
            .collect();
        prop_assert_eq!(got, expect);
    }

    #[test]
    fn encoder_rounds_to_the_wire_resolution(az in 0.0f64..360.0, d in 0.0f64..131.0) {
        let blocks = [EncodeBlock::uniform(az, d, 7); 12];
        let bytes = encode_data_packet(&blocks, 0, ReturnMode::Strongest, MODEL_VLP16).unwrap();
        let raw_az = u16::from_le_bytes([bytes[2], bytes[3]]);
        prop_assert_eq!(raw_az as u32, ((az * 100.0).round() as u32) % 36000);
        let raw_d = u16::from_le_bytes([bytes[4], bytes[5]]);
        prop_assert!((raw_d as f64 * 0.002 - d).abs() <= 0.001 + 1e-9);
        prop_assert_eq!(&bytes[0..2], &[0xFF, 0xEE]);
        prop_assert_eq!(bytes[1204], 0x37);
        prop_assert_eq!(bytes[1205], 0x22);
    }

    #[test]
    fn position_packet_round_trip(
        // 2000..2080: NMEA years have two digits (80–99 read as 19xx)
        t in 946_684_800.0f64..3_471_292_800.0, lat in -89.99f64..89.99, lon in -179.99f64..179.99,
        speed in 0.0f64..200.0, course in 0.0f64..359.9, valid in any::<bool>(), pps in 0u8..4
    ) {
        let utc = UtcDateTime::from_unix_seconds(t);
        let rmc = Gprmc { utc, valid, latitude_deg: lat, longitude_deg: lon, speed_knots: speed, course_deg: course };
        let sentence = rmc.to_sentence();
        let toh = ((t % 3600.0) * 1e6) as u32;
        let pps = PpsStatus::from_byte(pps).unwrap();
        let bytes = encode_position_packet(toh, pps, &sentence).unwrap();
        let p = decode_position_packet(&bytes).unwrap();
        prop_assert_eq!(p.toh_us, toh);
        prop_assert_eq!(p.pps, pps);
        prop_assert_eq!(&p.nmea, &sentence);
        let back = p.gprmc().unwrap();
        prop_assert_eq!(back.valid, valid);
        prop_assert!((back.utc.unix_seconds() - t).abs() <= 0.005 + 1e-6, "{} vs {}", back.utc.unix_seconds(), t);
        prop_assert!((back.latitude_deg - lat).abs() < 1e-8);
        prop_assert!((back.longitude_deg - lon).abs() < 1e-8);
        prop_assert!((back.speed_knots - speed).abs() <= 0.0005 + 1e-9);
        prop_assert!((back.course_deg - course).abs() <= 0.05 + 1e-9);
        // the hour from GPS
        let mut res = TimeResolver::new();
        prop_assert!(res.observe_position(&p, None) == valid);
    }

    /// Any byte string: decoding never panics; an error adds no point.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..1300)) {
        let mut dec = Decoder::new(DecoderConfig::default());
        let mut pts = Vec::new();
        if dec.decode(&bytes, 0.0, &mut pts).is_err() {
            prop_assert!(pts.is_empty());
        }
        let _ = decode_position_packet(&bytes);
        if let Ok(s) = std::str::from_utf8(&bytes) {
            let _ = Gprmc::parse(s);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Every firing without an echo is listed, with the direction its echo would have had:
    /// the same packet with every range set decodes to points along those directions.
    #[test]
    fn no_return_firings_point_where_their_echoes_would(
        start in 0u32..36000, step in 20u32..80, dual in any::<bool>(), ch in channels()
    ) {
        let blocks = blocks_from(start, step, &ch, dual);
        let mode = if dual { ReturnMode::Dual } else { ReturnMode::Strongest };
        let bytes = encode_data_packet(&blocks, 1000, mode, MODEL_VLP16).unwrap();
        let mut dec = Decoder::new(DecoderConfig::default());
        let mut pts = Vec::new();
        let info = dec.decode(&bytes, 0.0, &mut pts).unwrap();
        let mut none = Vec::new();
        prop_assert_eq!(dec.no_returns(&bytes, 1, &mut none).unwrap(), info.no_return);
        // the same firings at 10 m (all of them: the reference directions)
        let full: Vec<(u16, u8)> = ch.iter().map(|_| (5000u16, 10u8)).collect();
        let fb = encode_data_packet(&blocks_from(start, step, &full, dual), 1000, mode, MODEL_VLP16).unwrap();
        let mut dec2 = Decoder::new(DecoderConfig::default());
        let mut ref_pts = Vec::new();
        dec2.decode(&fb, 0.0, &mut ref_pts).unwrap();
        // in dual mode equal echoes merge into one point per firing
        let cols = if dual { 6 } else { 12 };
        prop_assert_eq!(ref_pts.len(), cols * 32);
        let mut k = 0;
        for col in 0..cols {
            for c in 0..32 {
                let b = if dual { 2 * col } else { col };
                let empty = ch[b * 32 + c].0 == 0 && (!dual || ch[(b + 1) * 32 + c].0 == 0);
                if !empty { continue; }
                let r = &none[k];
                k += 1;
                let p = &ref_pts[col * 32 + c];
                prop_assert_eq!(r.laser_id, p.laser_id);
                let off = VLP16_VERTICAL_OFFSET_MM[c % 16] as f32 * 1e-3;
                let d = [p.x / 10.0, p.y / 10.0, (p.z - off) / 10.0];
                let e = (0..3).map(|i| (d[i] - r.dir[i]).powi(2)).sum::<f32>().sqrt();
                prop_assert!(e < 1e-4, "direction {:?} vs {:?}", r.dir, d);
            }
        }
        prop_assert_eq!(k, none.len());
        // every third column only
        let mut some = Vec::new();
        dec.no_returns(&bytes, 3, &mut some).unwrap();
        prop_assert!(some.len() <= none.len());
    }
}
