//! lidarnav-sbp against the Python `sbp` 6.5.2 package's decodes of two real logs, frame for
//! frame and field for field.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lidarnav_core::FixMode;
use lidarnav_sbp::{Framer, Generation, SbpParser, SbpRecord};
use serde_json::Value;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/sbp/");
const FILES: [&str; 2] = ["roundtrip", "piksi_v2_20150423-154336"];

fn load(name: &str) -> (Vec<u8>, Vec<Value>) {
    let bin = std::fs::read(format!("{DIR}{name}.sbp")).unwrap();
    let gz = std::fs::File::open(format!("{DIR}{name}.decoded.jsonl.gz")).unwrap();
    let refs = BufReader::new(flate2::read::GzDecoder::new(gz))
        .lines()
        .map(|l| serde_json::from_str(&l.unwrap()).unwrap())
        .collect();
    (bin, refs)
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn u(v: &Value, k: &str) -> u64 {
    v[k].as_u64()
        .unwrap_or_else(|| panic!("field {k} missing in {v}"))
}
fn i(v: &Value, k: &str) -> i64 {
    v[k].as_i64()
        .unwrap_or_else(|| panic!("field {k} missing in {v}"))
}
fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("field {k} missing in {v}"))
}

/// The fix-mode tables of the SBP specification (as the shared README states them), written
/// out here independently of the crate's mapping.
fn expected_fix(name: &str, flags: u64) -> FixMode {
    let m = flags & 7;
    match name {
        "MsgPosLLH" => match m {
            0 => FixMode::Invalid,
            1 => FixMode::Spp,
            2 => FixMode::Dgnss,
            3 => FixMode::FloatRtk,
            4 => FixMode::FixedRtk,
            5 => FixMode::DeadReckoning,
            6 => FixMode::Sbas,
            _ => FixMode::Invalid,
        },
        "MsgBaselineNED" => match m {
            2 => FixMode::Dgnss,
            3 => FixMode::FloatRtk,
            4 => FixMode::FixedRtk,
            _ => FixMode::Invalid,
        },
        "MsgPosLLHDepA" => match m {
            0 => FixMode::Spp,
            1 => FixMode::FixedRtk,
            2 => FixMode::FloatRtk,
            _ => FixMode::Invalid,
        },
        "MsgBaselineNEDDepA" => match m {
            0 => FixMode::FloatRtk,
            1 => FixMode::FixedRtk,
            _ => FixMode::Invalid,
        },
        _ => unreachable!("{name}"),
    }
}

#[test]
fn framer_matches_reference_frame_for_frame() {
    for name in FILES {
        let (bin, refs) = load(name);
        let mut fr = Framer::new();
        let mut got = Vec::new();
        // Serial-like reads of varying size.
        let mut pos = 0;
        let mut k = 0usize;
        while pos < bin.len() {
            let n = (1 + (k * 37) % 300).min(bin.len() - pos);
            fr.push(&bin[pos..pos + n]);
            pos += n;
            k += 1;
            while let Some(f) = fr.next_frame() {
                got.push(f.to_owned());
            }
        }
        fr.finish();
        while let Some(f) = fr.next_frame() {
            got.push(f.to_owned());
        }
        assert_eq!(got.len(), refs.len(), "{name}: frame count");
        for (g, r) in got.iter().zip(&refs) {
            assert_eq!(g.offset, u(r, "offset"), "{name} frame {}", r["i"]);
            assert_eq!(u64::from(g.msg_type), u(r, "msg_type"));
            assert_eq!(u64::from(g.sender), u(r, "sender"));
            assert_eq!(g.payload.len() as u64, u(r, "length"));
            assert_eq!(u64::from(g.crc), u(r, "crc"));
            assert_eq!(g.to_bytes(), hex(r["raw_hex"].as_str().unwrap()));
        }
        assert!(fr.skips().is_empty(), "{name}: {:?}", fr.skips());
    }
}

#[test]
fn records_match_reference_field_for_field_and_re_encode_byte_exactly() {
    for name in FILES {
        let (bin, refs) = load(name);
        let mut p = SbpParser::new();
        let mut msgs = p.push_and_collect(&bin);
        p.finish();
        msgs.extend(std::iter::from_fn(|| p.next_message()));
        assert_eq!(msgs.len(), refs.len(), "{name}");
        let mut interpreted = BTreeMap::<String, usize>::new();
        let mut other = BTreeMap::<u16, u64>::new();
        for (m, r) in msgs.iter().zip(&refs) {
            let ctx = format!("{name} frame {}", r["i"]);
            assert_eq!(m.offset, u(r, "offset"), "{ctx}");
            assert_eq!(u64::from(m.msg_type), u(r, "msg_type"), "{ctx}");
            assert_eq!(u64::from(m.sender), u(r, "sender"), "{ctx}");
            assert_eq!(u64::from(m.crc), u(r, "crc"), "{ctx}");
            let rn = r["name"].as_str().unwrap();
            let fl = &r["fields"];
            let raw = hex(r["raw_hex"].as_str().unwrap());
            match &m.record {
                SbpRecord::PosLlh(x) => {
                    let gen = match rn {
                        "MsgPosLLH" => Generation::Current,
                        "MsgPosLLHDepA" => Generation::DepA,
                        _ => panic!("{ctx}: PosLlh from {rn}"),
                    };
                    assert_eq!(x.generation, gen);
                    assert_eq!(u64::from(x.tow_ms), u(fl, "tow"), "{ctx}");
                    assert_eq!(x.lat_deg, f(fl, "lat"), "{ctx}");
                    assert_eq!(x.lon_deg, f(fl, "lon"), "{ctx}");
                    assert_eq!(x.height_m, f(fl, "height"), "{ctx}");
                    assert_eq!(x.h_acc_m, f(fl, "h_accuracy") / 1000.0, "{ctx}");
                    assert_eq!(x.v_acc_m, f(fl, "v_accuracy") / 1000.0, "{ctx}");
                    assert_eq!(u64::from(x.n_sats), u(fl, "n_sats"), "{ctx}");
                    assert_eq!(u64::from(x.flags), u(fl, "flags"), "{ctx}");
                    assert_eq!(x.fix, expected_fix(rn, u(fl, "flags")), "{ctx}");
                }
                SbpRecord::BaselineNed(x) => {
                    let gen = match rn {
                        "MsgBaselineNED" => Generation::Current,
                        "MsgBaselineNEDDepA" => Generation::DepA,
                        _ => panic!("{ctx}: BaselineNed from {rn}"),
                    };
                    assert_eq!(x.generation, gen);
                    assert_eq!(u64::from(x.tow_ms), u(fl, "tow"), "{ctx}");
                    assert_eq!(x.n_m, i(fl, "n") as f64 / 1000.0, "{ctx}");
                    assert_eq!(x.e_m, i(fl, "e") as f64 / 1000.0, "{ctx}");
                    assert_eq!(x.d_m, i(fl, "d") as f64 / 1000.0, "{ctx}");
                    assert_eq!(x.h_acc_m, f(fl, "h_accuracy") / 1000.0, "{ctx}");
                    assert_eq!(x.v_acc_m, f(fl, "v_accuracy") / 1000.0, "{ctx}");
                    assert_eq!(u64::from(x.n_sats), u(fl, "n_sats"), "{ctx}");
                    assert_eq!(u64::from(x.flags), u(fl, "flags"), "{ctx}");
                    assert_eq!(x.fix, expected_fix(rn, u(fl, "flags")), "{ctx}");
                }
                SbpRecord::GpsTime(x) => {
                    let gen = match rn {
                        "MsgGPSTime" => Generation::Current,
                        "MsgGPSTimeDepA" => Generation::DepA,
                        _ => panic!("{ctx}: GpsTime from {rn}"),
                    };
                    assert_eq!(x.generation, gen);
                    assert_eq!(u64::from(x.week), u(fl, "wn"), "{ctx}");
                    assert_eq!(u64::from(x.tow_ms), u(fl, "tow"), "{ctx}");
                    assert_eq!(i64::from(x.ns_residual), i(fl, "ns_residual"), "{ctx}");
                    assert_eq!(u64::from(x.flags), u(fl, "flags"), "{ctx}");
                    let secs = u(fl, "wn") as f64 * 604_800.0
                        + u(fl, "tow") as f64 / 1000.0
                        + i(fl, "ns_residual") as f64 * 1e-9;
                    assert!((x.gps_seconds() - secs).abs() < 1e-6, "{ctx}");
                }
                SbpRecord::UtcTime(x) => {
                    assert_eq!(rn, "MsgUtcTime", "{ctx}");
                    assert_eq!(u64::from(x.flags), u(fl, "flags"));
                    assert_eq!(u64::from(x.tow_ms), u(fl, "tow"));
                    assert_eq!(u64::from(x.year), u(fl, "year"));
                    assert_eq!(u64::from(x.month), u(fl, "month"));
                    assert_eq!(u64::from(x.day), u(fl, "day"));
                    assert_eq!(u64::from(x.hours), u(fl, "hours"));
                    assert_eq!(u64::from(x.minutes), u(fl, "minutes"));
                    assert_eq!(u64::from(x.seconds), u(fl, "seconds"));
                    assert_eq!(u64::from(x.ns), u(fl, "ns"));
                }
                SbpRecord::Other { msg_type, len, .. } => {
                    assert!(
                        !matches!(
                            rn,
                            "MsgPosLLH"
                                | "MsgPosLLHDepA"
                                | "MsgBaselineNED"
                                | "MsgBaselineNEDDepA"
                                | "MsgGPSTime"
                                | "MsgGPSTimeDepA"
                                | "MsgUtcTime"
                        ),
                        "{ctx}: {rn} not interpreted"
                    );
                    assert_eq!(u64::from(*len), u(r, "length"));
                    *other.entry(*msg_type).or_insert(0) += 1;
                    continue;
                }
            }
            *interpreted.entry(rn.to_string()).or_insert(0) += 1;
            // The encoder reproduces the real frame byte for byte.
            assert_eq!(m.record.encode().unwrap(), raw, "{ctx}: re-encoded frame");
        }
        assert_eq!(p.passed_through(), &other, "{name}");
        assert!(p.skips().is_empty(), "{name}: {:?}", p.skips());
        eprintln!("{name}: interpreted {interpreted:?}");
        let expect_kinds: &[&str] = if name == "roundtrip" {
            &["MsgPosLLH", "MsgBaselineNED", "MsgGPSTime", "MsgUtcTime"]
        } else {
            &["MsgPosLLHDepA", "MsgBaselineNEDDepA", "MsgGPSTimeDepA"]
        };
        for k in expect_kinds {
            assert!(
                interpreted.get(*k).copied().unwrap_or(0) > 100,
                "{name}: {k}"
            );
        }
    }
}

#[test]
fn original_piksi_log_has_fixed_rtk_baselines() {
    // The 2015 log is a fixed-RTK baseline (shared README); DepA flags 1 = fixed.
    let (bin, _) = load("piksi_v2_20150423-154336");
    let mut p = SbpParser::new();
    p.push(&bin);
    p.finish();
    let fixes: Vec<FixMode> = std::iter::from_fn(|| p.next_message())
        .filter_map(|m| match m.record {
            SbpRecord::BaselineNed(b) => Some(b.fix),
            _ => None,
        })
        .collect();
    assert!(!fixes.is_empty());
    assert!(fixes.iter().all(|f| f.is_fixed_rtk()), "{fixes:?}");
}
