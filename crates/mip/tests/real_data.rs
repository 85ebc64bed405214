//! lidarnav-mip against mip_sdk: its decode of a real 8 384-packet stream (every packet, every
//! field, every value) and its packet example's expected bytes and checksums.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lidarnav_core::SkipStats;
use lidarnav_mip::{
    build_packet, decode_fields, encode_packet, fletcher16, Framer, MipField, MipParser, MipRecord,
};
use serde_json::Value;
use std::io::{BufRead, BufReader};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/mip/");

fn load() -> (Vec<u8>, Vec<Value>) {
    let bin = std::fs::read(format!("{DIR}mip_data.bin")).unwrap();
    let gz = std::fs::File::open(format!("{DIR}mip_data.mipsdk_decoded.jsonl.gz")).unwrap();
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

fn f32s(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

fn f32v(v: &Value, k: &str) -> f32 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}")) as f32
}

/// Checks one decoded field against mip_sdk's JSON for it.
fn check_field(ctx: &str, f: &MipField, r: &Value) {
    let mut data = Vec::new();
    f.write_data(&mut data);
    assert_eq!(
        u64::from(f.descriptor()),
        r["desc"].as_u64().unwrap(),
        "{ctx}"
    );
    assert_eq!(data, hex(r["payload_hex"].as_str().unwrap()), "{ctx}: data");
    let name = r["name"].as_str();
    match (name, f) {
        (Some("scaled_accel_g"), MipField::ScaledAccel(v))
        | (Some("scaled_gyro_rad_s"), MipField::ScaledGyro(v))
        | (Some("scaled_mag_gauss"), MipField::ScaledMag(v)) => {
            assert_eq!(v.to_vec(), f32s(&r["v"]), "{ctx}");
        }
        (Some("comp_euler_rad"), MipField::CompEuler(v)) => {
            assert_eq!(
                *v,
                [f32v(r, "roll"), f32v(r, "pitch"), f32v(r, "yaw")],
                "{ctx}"
            );
        }
        (Some("filter_euler_rad"), MipField::FilterEuler(e)) => {
            assert_eq!(
                [e.roll, e.pitch, e.yaw],
                [f32v(r, "roll"), f32v(r, "pitch"), f32v(r, "yaw")],
                "{ctx}"
            );
            assert_eq!(
                u64::from(e.valid),
                r["valid_flags"].as_u64().unwrap(),
                "{ctx}"
            );
        }
        (Some("reference_time_ns"), MipField::ReferenceTime(ns)) => {
            assert_eq!(*ns, r["ns"].as_u64().unwrap(), "{ctx}");
        }
        (Some("reference_time_delta_ns"), MipField::ReferenceTimeDelta(ns)) => {
            assert_eq!(*ns, r["dt_ns"].as_u64().unwrap(), "{ctx}");
        }
        (None, MipField::Raw { .. }) => {}
        (n, f) => panic!("{ctx}: mip_sdk says {n:?}, we decoded {f:?}"),
    }
}

#[test]
fn every_packet_and_field_matches_mip_sdk() {
    let (bin, refs) = load();
    assert_eq!(refs.len(), 8384);
    let mut fr = Framer::new();
    let mut skips = SkipStats::new();
    let mut got = Vec::new();
    // Serial-like reads of varying size.
    let (mut pos, mut k) = (0usize, 0usize);
    while pos < bin.len() {
        let n = (1 + (k * 53) % 200).min(bin.len() - pos);
        fr.push(&bin[pos..pos + n]);
        pos += n;
        k += 1;
        while let Some(p) = fr.next_packet() {
            let fields = decode_fields(&p, &mut skips).unwrap();
            got.push((p.offset, p.descriptor_set, p.to_bytes(), fields));
        }
    }
    fr.finish();
    assert!(fr.next_packet().is_none());
    assert_eq!(got.len(), refs.len());
    let mut offset = 0u64;
    for ((off, set, raw, fields), r) in got.iter().zip(&refs) {
        let ctx = format!("packet {}", r["i"]);
        let rraw = hex(r["raw_hex"].as_str().unwrap());
        assert_eq!(*off, offset, "{ctx}");
        offset += rraw.len() as u64;
        assert_eq!(u64::from(*set), r["desc_set"].as_u64().unwrap(), "{ctx}");
        assert_eq!(raw, &rraw, "{ctx}");
        let rf = r["fields"].as_array().unwrap();
        assert_eq!(fields.len(), rf.len(), "{ctx}");
        for (j, (f, rfj)) in fields.iter().zip(rf).enumerate() {
            check_field(&format!("{ctx} field {j}"), f, rfj);
        }
        // The encoder rebuilds the real packet byte for byte from the decoded fields.
        assert_eq!(
            encode_packet(*set, fields).unwrap(),
            rraw,
            "{ctx}: re-encoded"
        );
    }
    assert_eq!(offset, bin.len() as u64);
    assert!(
        fr.skips().is_empty() && skips.is_empty(),
        "{:?} {skips:?}",
        fr.skips()
    );
}

#[test]
fn records_re_encode_every_real_packet() {
    let (bin, refs) = load();
    let mut p = MipParser::new();
    let mut got = p.push_and_collect(&bin);
    p.finish();
    got.extend(std::iter::from_fn(|| p.next_packet()));
    assert_eq!(got.len(), refs.len());
    let (mut imu, mut att, mut mag, mut euler_valid) = (0, 0, 0, 0);
    let (mut norm_sum, mut norm_n) = (0.0, 0.0);
    for (m, r) in got.iter().zip(&refs) {
        let rraw = hex(r["raw_hex"].as_str().unwrap());
        assert_eq!(m.record.encode().unwrap(), rraw, "packet {}", r["i"]);
        match &m.record {
            MipRecord::Imu(s) => {
                imu += 1;
                mag += usize::from(s.mag_gauss.is_some());
                assert!(s.extra.is_empty());
                if let Some(a) = s.accel_mps2() {
                    norm_sum += (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                    norm_n += 1.0;
                }
            }
            MipRecord::Attitude(s) => {
                att += 1;
                euler_valid += usize::from(s.valid_rpy().is_some());
                assert!(s.reference_time_ns.is_some());
            }
            MipRecord::Other { .. } => {}
        }
    }
    assert_eq!((imu, att), (4473 + 1790 + 894, 714));
    assert_eq!(mag, 3578);
    // Mostly at rest: the mean specific force is about one g, so the g → m/s² scale is right.
    let mean = norm_sum / norm_n;
    assert!((mean - 9.80665).abs() < 0.3, "{mean}");
    assert!(euler_valid > 0);
    // Fields kept raw: the one base-command ACK (0x01/0xF1).
    assert_eq!(p.raw_fields().get(&(0x01, 0xF1)), Some(&1));
    assert_eq!(p.raw_fields().len(), 1);
    assert!(p.skips().is_empty());
}

/// `(descriptor set, packet bytes, fields)` of each finished packet (`chk=valid`) in mip_sdk's
/// packet example output.
/// `(descriptor set, packet bytes, [(set, descriptor, data)])`.
type ExamplePacket = (u8, Vec<u8>, Vec<(u8, u8, Vec<u8>)>);

fn cpp_check_packets() -> Vec<ExamplePacket> {
    let text = std::fs::read_to_string(format!("{DIR}packet_example_cpp_check.txt")).unwrap();
    let mut out: Vec<ExamplePacket> = Vec::new();
    let mut current: Option<usize> = None;
    for line in text.lines() {
        if let Some(i) = line.find("desc_set=0x") {
            current = None;
            if line.contains("chk=valid") {
                let set = u8::from_str_radix(&line[i + 11..i + 13], 16).unwrap();
                let a = line.rfind('[').unwrap();
                let b = line.rfind(']').unwrap();
                out.push((set, hex(&line[a + 1..b]), Vec::new()));
                current = Some(out.len() - 1);
            }
        } else if let (Some(c), Some(rest)) = (current, line.trim().strip_prefix('(')) {
            let s = u8::from_str_radix(&rest[0..2], 16).unwrap();
            let d = u8::from_str_radix(&rest[3..5], 16).unwrap();
            let a = rest.find('[').unwrap();
            let b = rest.find(']').unwrap();
            out[c].2.push((s, d, hex(&rest[a + 1..b])));
        }
    }
    out
}

#[test]
fn encoder_reproduces_mip_sdk_example_packets() {
    let pk = cpp_check_packets();
    assert!(pk.len() >= 6, "{}", pk.len());
    for (set, bytes, fields) in &pk {
        // The checksum as mip_sdk computed it.
        let n = bytes.len();
        assert_eq!(
            fletcher16(&bytes[..n - 2]).to_be_bytes(),
            [bytes[n - 2], bytes[n - 1]]
        );
        let raw: Vec<(u8, &[u8])> = fields
            .iter()
            .map(|(s, d, data)| {
                assert_eq!(s, set);
                (*d, data.as_slice())
            })
            .collect();
        assert_eq!(&build_packet(*set, &raw).unwrap(), bytes);
        // Decoding and re-encoding gives the same bytes too.
        let mut p = MipParser::new();
        let got = p.push_and_collect(bytes);
        assert_eq!(got.len(), 1);
        assert_eq!(&got[0].record.encode().unwrap(), bytes);
    }
}

#[test]
fn example_sensor_packet_values_match_mip_sdk_printout() {
    // "Sensor Data packet: Ref Time = 23067000000, Scaled Accel = (0.077592, 0.000061,
    // -0.979233), Scaled Gyro = (-0.002138, -0.003283, -0.005192)".
    let pk = cpp_check_packets();
    let (_, bytes, _) = pk.iter().find(|(s, _, _)| *s == 0x80).unwrap();
    let mut p = MipParser::new();
    let got = p.push_and_collect(bytes);
    let MipRecord::Imu(s) = &got[0].record else {
        panic!("{:?}", got[0]);
    };
    assert_eq!(s.reference_time_ns, Some(23_067_000_000));
    let close = |a: [f32; 3], b: [f64; 3]| {
        a.iter()
            .zip(b)
            .all(|(x, y)| (f64::from(*x) - y).abs() <= 0.5e-6 + 1e-9)
    };
    assert!(close(s.accel_g.unwrap(), [0.077592, 0.000061, -0.979233]));
    assert!(close(
        s.gyro_rad_s.unwrap(),
        [-0.002138, -0.003283, -0.005192]
    ));
    assert!(s.delta_theta_rad.is_some() && s.delta_velocity_g_s.is_some());
}
