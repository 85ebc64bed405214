//! Our decoder against independent decoders on real VLP-16 captures:
//! velodyne-decoder 3.1.0 (per-packet decodes, position packets, scan stamps) and nebula's
//! golden cloud of the last scan of the dual-return capture.
//!
//! Systematic differences, and why they stay inside the tolerances:
//! - velodyne-decoder rounds each firing's interpolated azimuth to 0.01° before taking sin/cos
//!   and interpolates with one rate per packet, `(az[11] − az[0]) / (time of block 11 − block 0)`;
//!   we interpolate with the mean of the plausible block steps and do not round. On these
//!   captures (full 360° field of view, no gaps) the two rates agree and the difference is the
//!   rounding, ≤ 0.005° (≤ 5 mm only beyond 57 m). Across a field-of-view gap its rate would
//!   include the gap; see `fov_gap_uses_measured_rate` in `tests/robustness.rs`.
//! - velodyne-decoder's VLP-16 vertical offsets are `41.91 mm · tan(−elevation)`; ours are the
//!   manual's table (rounded to 0.1 mm): ≤ 0.05 mm apart.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use common::*;
use lidarnav_core::{HostTime, ReturnType};
use lidarnav_velodyne::*;
use std::collections::HashMap;

const AZ_TOL_DEG: f64 = 0.12;
const XYZ_TOL_M: f64 = 0.005;

struct Summary {
    data_packets: usize,
    position_packets: usize,
    per_packet_points: usize,
    ranges: Vec<(usize, usize)>,
    scan_device: Vec<f64>,
}

fn summary(name: &str) -> Summary {
    let text = std::fs::read_to_string(format!("{DATA}{name}")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    Summary {
        data_packets: v["data_packets"].as_u64().unwrap() as usize,
        position_packets: v["position_packets"].as_u64().unwrap() as usize,
        per_packet_points: v["per_packet_points"].as_u64().unwrap() as usize,
        ranges: v["scan_packet_ranges_half_open"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                (
                    r[0].as_u64().unwrap() as usize,
                    r[1].as_u64().unwrap() as usize,
                )
            })
            .collect(),
        scan_device: v["scan_device"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect(),
    }
}

/// Decodes every data packet on its own and compares it point by point with velodyne-decoder.
fn compare_with_vd(pcap: &str, csv: &str, summ: &str) -> (usize, f64, f64) {
    let dgs = datagrams(pcap);
    let data: Vec<&Datagram> = dgs.iter().filter(|d| d.is_data_packet()).collect();
    let s = summary(summ);
    assert_eq!(data.len(), s.data_packets);
    assert_eq!(
        dgs.iter().filter(|d| d.is_position_packet()).count(),
        s.position_packets
    );
    let rows = vd_rows(csv);
    assert_eq!(rows.len(), s.per_packet_points);
    let mut by_pkt: HashMap<usize, Vec<&VdRow>> = HashMap::new();
    for r in &rows {
        by_pkt.entry(r.pkt).or_default().push(r);
    }
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut pts = Vec::new();
    let (mut n, mut max_az, mut max_xyz) = (0usize, 0f64, 0f64);
    for (i, d) in data.iter().enumerate() {
        pts.clear();
        let info = dec.decode(&d.payload, 0.0, &mut pts).unwrap();
        let refs = by_pkt.remove(&i).unwrap_or_default();
        assert_eq!(pts.len(), refs.len(), "packet {i}: point count");
        for (p, r) in pts.iter().zip(&refs) {
            assert_eq!(r.toh_us, info.toh_us, "packet {i}");
            assert!(
                (d.time.as_secs_f64() - r.host_ts).abs() < 2e-6,
                "packet {i}: host time"
            );
            assert_eq!(p.ring, r.ring, "packet {i}: ring");
            assert_eq!(
                p.return_type.code(),
                r.return_type,
                "packet {i}: return type"
            );
            assert_eq!(p.intensity, r.intensity, "packet {i}: intensity");
            let dt = p.time - info.toh_us as f64 * 1e-6 - r.time;
            assert!(
                dt.abs() < 1e-7,
                "packet {i}: firing time {} vs {}",
                p.time,
                r.time
            );
            let e = ((p.x as f64 - r.x).powi(2)
                + (p.y as f64 - r.y).powi(2)
                + (p.z as f64 - r.z).powi(2))
            .sqrt();
            assert!(
                e <= XYZ_TOL_M,
                "packet {i}: xyz differ by {e} m: {p:?} vs {r:?}"
            );
            max_xyz = max_xyz.max(e);
            if r.x.hypot(r.y) > 0.3 {
                // the sensor's azimuth is clockwise: az = atan2(−y, x)
                let vd_az = (-r.y).atan2(r.x).to_degrees();
                let a = ang_diff_deg(p.azimuth as f64, vd_az);
                assert!(
                    a <= AZ_TOL_DEG,
                    "packet {i}: azimuth {} vs {}",
                    p.azimuth,
                    vd_az
                );
                max_az = max_az.max(a);
            }
            n += 1;
        }
    }
    assert!(by_pkt.is_empty());
    (n, max_az, max_xyz)
}

#[test]
fn mrpt_strongest_matches_velodyne_decoder() {
    let (n, az, xyz) = compare_with_vd(
        "sample_velodyne_vlp16_gps.pcap.gz",
        "sample_velodyne_vlp16_gps.vd_packets.csv.gz",
        "sample_velodyne_vlp16_gps.vd_summary.json",
    );
    assert_eq!(n, 73486);
    eprintln!(
        "mrpt: {n} points, max azimuth diff {az:.4}°, max xyz diff {:.2} mm",
        xyz * 1e3
    );
}

#[test]
fn nebula_dual_matches_velodyne_decoder() {
    let (n, az, xyz) = compare_with_vd(
        "nebula_vlp16_dual.pcap.gz",
        "nebula_vlp16_dual.vd_packets.csv.gz",
        "nebula_vlp16_dual.vd_summary.json",
    );
    assert_eq!(n, 59414);
    eprintln!(
        "nebula: {n} points, max azimuth diff {az:.4}°, max xyz diff {:.2} mm",
        xyz * 1e3
    );
}

#[test]
fn position_packets_match_velodyne_decoder_and_reencode_byte_for_byte() {
    let dgs = datagrams("sample_velodyne_vlp16_gps.pcap.gz");
    let text = String::from_utf8(gunzip("sample_velodyne_vlp16_gps.vd_telemetry.csv.gz")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "i,host_ts,usec_since_toh,pps_status,nmea_sentence"
    );
    let pos: Vec<&Datagram> = dgs.iter().filter(|d| d.is_position_packet()).collect();
    let mut n = 0;
    for (d, line) in pos.iter().zip(lines) {
        // the sentence is the last column, quoted because it holds commas
        let (head, nmea) = line.split_once(",\"").unwrap();
        let nmea = nmea.trim_end_matches('"');
        let f: Vec<&str> = head.split(',').collect();
        let p = decode_position_packet(&d.payload).unwrap();
        assert_eq!(p.toh_us, f[2].parse::<u32>().unwrap());
        let pps = match f[3] {
            "ABSENT" => PpsStatus::Absent,
            "SYNCHRONIZING" => PpsStatus::Synchronizing,
            "LOCKED" => PpsStatus::Locked,
            "ERROR" => PpsStatus::Error,
            other => panic!("{other}"),
        };
        assert_eq!(p.pps, pps);
        assert_eq!(p.nmea, nmea);
        let rmc = p.gprmc().unwrap();
        assert!(rmc.valid);
        // the sentence is 08:18:02 on 2016-01-21, at 36°49.7478558'N 2°24.4542928'W
        assert!((rmc.latitude_deg - (36.0 + 49.7478558 / 60.0)).abs() < 1e-9);
        assert!((rmc.longitude_deg + (2.0 + 24.4542928 / 60.0)).abs() < 1e-9);
        let again = encode_position_packet(p.toh_us, p.pps, &p.nmea).unwrap();
        assert_eq!(
            &again[..],
            &d.payload[..],
            "position packet {n} re-encodes byte for byte"
        );
        n += 1;
    }
    assert_eq!(n, 57);
}

/// velodyne-decoder stamps a scan with the absolute device time of its last packet; our time
/// resolution must give the same instants: from GPRMC on the MRPT capture, from the host
/// clock on the nebula capture (no position packets).
fn check_scan_times(pcap: &str, summ: &str, expect: TimeSource) {
    let dgs = datagrams(pcap);
    let s = summary(summ);
    let mut res = TimeResolver::new();
    let mut abs = Vec::new();
    for d in &dgs {
        if d.is_position_packet() {
            let p = decode_position_packet(&d.payload).unwrap();
            res.observe_position(&p, Some(d.time));
        } else if d.is_data_packet() {
            let toh = packet_toh_us(&d.payload).unwrap();
            let (hour, src) = res.hour_start(toh, Some(d.time));
            // before the first position packet only the host clock is known
            if res.has_gps() || expect == TimeSource::Host {
                assert_eq!(src, expect);
            }
            abs.push(hour + toh as f64 * 1e-6);
        }
    }
    for (&(_, end), &dev) in s.ranges.iter().zip(&s.scan_device) {
        let ours = abs[end - 1];
        assert!(
            (ours - dev).abs() < 2e-6,
            "scan ending at packet {end}: {ours} vs {dev}"
        );
    }
}

#[test]
fn hour_from_gprmc_matches_velodyne_decoder() {
    check_scan_times(
        "sample_velodyne_vlp16_gps.pcap.gz",
        "sample_velodyne_vlp16_gps.vd_summary.json",
        TimeSource::Gps,
    );
}

#[test]
fn hour_from_host_clock_matches_velodyne_decoder() {
    check_scan_times(
        "nebula_vlp16_dual.pcap.gz",
        "nebula_vlp16_dual.vd_summary.json",
        TimeSource::Host,
    );
}

/// The assembler cuts revolutions at 0°. Reference: velodyne-decoder's own points split where
/// their azimuth, `atan2(−y, x)`, wraps (velodyne-decoder's scan batcher cuts by time, not at
/// 0°, so its scan sizes are not comparable). A point within 0.01° of 0° may fall on either
/// side, as velodyne-decoder rounds azimuths to 0.01°.
#[test]
fn revolutions_cut_at_the_azimuth_wrap() {
    for (pcap, csv) in [
        (
            "sample_velodyne_vlp16_gps.pcap.gz",
            "sample_velodyne_vlp16_gps.vd_packets.csv.gz",
        ),
        (
            "nebula_vlp16_dual.pcap.gz",
            "nebula_vlp16_dual.vd_packets.csv.gz",
        ),
    ] {
        let rows = vd_rows(csv);
        let mut expect = vec![0usize];
        let mut near_zero = 0;
        let mut last: Option<f64> = None;
        for r in &rows {
            let az = (-r.y).atan2(r.x).to_degrees().rem_euclid(360.0);
            if !(0.02..359.98).contains(&az) {
                near_zero += 1;
            }
            if let Some(l) = last {
                if az + 10.0 < l {
                    expect.push(0);
                }
            }
            last = Some(az);
            *expect.last_mut().unwrap() += 1;
        }
        let dgs = datagrams(pcap);
        let mut asm = RevolutionAssembler::new(Decoder::new(DecoderConfig::default()), 0.0);
        let mut revs = Vec::new();
        for d in dgs.iter().filter(|d| d.is_data_packet()) {
            let (r, _) = asm.push(&d.payload, 0.0).unwrap();
            revs.extend(r);
        }
        while let Some(r) = asm.finish() {
            revs.push(r);
        }
        let sizes: Vec<usize> = revs.iter().map(|r| r.points.len()).collect();
        assert_eq!(sizes.len(), expect.len(), "{pcap}: {sizes:?} vs {expect:?}");
        assert_eq!(sizes.iter().sum::<usize>(), rows.len());
        for (a, b) in sizes.iter().zip(&expect) {
            assert!(
                a.abs_diff(*b) <= near_zero,
                "{pcap}: {sizes:?} vs {expect:?}"
            );
        }
        assert!(!revs[0].complete && !revs.last().unwrap().complete);
        assert!(revs[1..revs.len() - 1].iter().all(|r| r.complete));
        for r in &revs[1..] {
            assert!(r.points[0].azimuth < 1.0, "{}", r.points[0].azimuth);
            assert!(r.points.last().unwrap().azimuth > 355.0 || !r.complete);
        }
        eprintln!("{pcap}: revolutions {sizes:?}, velodyne-decoder {expect:?}");
    }
}

/// Nebula's golden decode of the last scan (a PCD written by nebula): every one of its points
/// must be one of ours, with the same ring and return type, azimuth within 0.12° and xyz
/// within 5 mm.
#[test]
fn nebula_golden_pcd_last_scan() {
    let pcd = gunzip("1673400472138016708.pcd.gz");
    let hdr_end = pcd.windows(12).position(|w| w == b"DATA binary\n").unwrap() + 12;
    let header = std::str::from_utf8(&pcd[..hdr_end]).unwrap();
    let field = |k: &str| {
        header
            .lines()
            .find(|l| l.starts_with(k))
            .unwrap()
            .split_whitespace()
            .skip(1)
            .collect::<Vec<_>>()
            .join(" ")
    };
    assert_eq!(
        field("FIELDS"),
        "x y z intensity return_type channel azimuth elevation distance time_stamp"
    );
    assert_eq!(field("SIZE"), "4 4 4 1 1 2 4 4 4 4");
    assert_eq!(field("TYPE"), "F F F U U U F F F U");
    let n: usize = field("POINTS").parse().unwrap();
    let body = &pcd[hdr_end..];
    const REC: usize = 4 * 3 + 1 + 1 + 2 + 4 * 4;
    assert_eq!(body.len(), n * REC);
    let f32at = |r: &[u8], o: usize| f32::from_le_bytes([r[o], r[o + 1], r[o + 2], r[o + 3]]);

    // our decode of every packet, keyed by (ring, raw distance)
    // nebula decoded with its own VLP16.yaml, which has no vertical offsets: decode with it
    let dgs = datagrams("nebula_vlp16_dual.pcap.gz");
    let mut dec = Decoder::new(DecoderConfig {
        calibration: nebula_calibration(),
        ..Default::default()
    });
    let mut pts = Vec::new();
    // per point: the azimuth of its block pair (degrees) and whether it is the packet's last pair
    let mut block_az = Vec::new();
    for d in dgs.iter().filter(|d| d.is_data_packet()) {
        let start = pts.len();
        let info = dec.decode(&d.payload, 0.0, &mut pts).unwrap();
        for p in &pts[start..] {
            let t = p.time - info.toh_us as f64 * 1e-6;
            let col = (t / 110.592e-6 + 1e-6).floor() as usize;
            let seq = usize::from(t - col as f64 * 110.592e-6 > 55.0e-6);
            let ch = seq * 16 + p.laser_id as usize;
            let o = 2 * col * 100 + 2;
            let az = u16::from_le_bytes([d.payload[o], d.payload[o + 1]]) as f64 * 0.01;
            // the other block of the pair holds no echo for this firing
            let other = if p.return_type == ReturnType::Last {
                2 * col + 1
            } else {
                2 * col
            };
            let q = other * 100 + 4 + 3 * ch;
            let partner_zero = u16::from_le_bytes([d.payload[q], d.payload[q + 1]]) == 0;
            block_az.push((az, col == 5, partner_zero));
        }
    }
    let mut index: HashMap<(u8, u32), Vec<usize>> = HashMap::new();
    for (i, p) in pts.iter().enumerate() {
        index
            .entry((p.ring, (p.distance / 0.002).round() as u32))
            .or_default()
            .push(i);
    }
    let (mut max_az, mut max_xyz, mut held, mut shifted) = (0f64, 0f64, 0usize, 0usize);
    for (k, r) in body.chunks_exact(REC).enumerate() {
        let (x, y, z) = (f32at(r, 0) as f64, f32at(r, 4) as f64, f32at(r, 8) as f64);
        let nebula_rt = r[13];
        let ring = u16::from_le_bytes([r[14], r[15]]) as u8;
        let az = (f32at(r, 16) as f64).to_degrees();
        let dist = f32at(r, 24) as f64;
        // nebula's return-type codes in this capture: 6 where both echoes are equal; 4 and 9
        // for the echo of the even ("last") block, 5 and 10 for the odd ("strongest") block
        // (e.g. packet 456, blocks 2/3, laser 15 of the second sequence: the even block's
        // 2.246 m echo is nebula's code 9, the odd block's 0.734 m echo code 5; nebula names
        // them by distance order and intensity, we by block as velodyne-decoder does)
        let rt = match nebula_rt {
            6 => ReturnType::Both,
            4 | 9 => ReturnType::Last,
            5 | 10 => ReturnType::Strongest,
            other => panic!("point {k}: unexpected nebula return type {other}"),
        };
        let raw = (dist / 0.002).round() as u32;
        let cands: Vec<usize> = index
            .get(&(ring, raw))
            .into_iter()
            .flatten()
            .copied()
            .filter(|&i| {
                pts[i].return_type == rt
                    // nebula also calls a lone echo (the other block empty) "identical"
                    || (nebula_rt == 6 && block_az[i].2)
            })
            .collect();
        let close = |i: usize| ang_diff_deg(pts[i].azimuth as f64, az);
        let best = cands
            .iter()
            .copied()
            .min_by(|&a, &b| close(a).total_cmp(&close(b)));
        let best = best.unwrap_or_else(|| {
            panic!("nebula point {k} (ring {ring}, {dist} m, {rt:?}) has no match")
        });
        let p = &pts[best];
        let a = close(best);
        let e =
            ((p.x as f64 - x).powi(2) + (p.y as f64 - y).powi(2) + (p.z as f64 - z).powi(2)).sqrt();
        if a <= AZ_TOL_DEG && e <= XYZ_TOL_M {
            max_az = max_az.max(a);
            max_xyz = max_xyz.max(e);
        } else {
            // Systematic difference (see the module comment): nebula times the blocks of a
            // dual-return packet as if single-return (block b at b·110.592 µs, so the odd block
            // of a pair one column late) and interpolates its azimuth from that time, and holds
            // the azimuth over the packet's last block pair. velodyne-decoder and we follow the
            // manual: a block pair is one firing. Such a point must still be ours up to that
            // azimuth: same ring, return type and range, and ours rotated about z to nebula's
            // azimuth gives nebula's xyz.
            assert!(
                a <= 0.5,
                "nebula point {k}: azimuth {az} vs ours {}",
                p.azimuth
            );
            if block_az[best].1 {
                held += 1;
            } else {
                shifted += 1;
            }
        }
        let xy = (p.x as f64).hypot(p.y as f64);
        let (ex, ey) = (xy * az.to_radians().cos(), -xy * az.to_radians().sin());
        let e = ((ex - x).powi(2) + (ey - y).powi(2) + (p.z as f64 - z).powi(2)).sqrt();
        assert!(
            e <= XYZ_TOL_M,
            "nebula point {k}: ours rotated to nebula's azimuth differs by {e} m"
        );
    }
    let direct = n - held - shifted;
    assert!(
        direct * 10 >= n * 8,
        "only {direct} of {n} points agree within the tolerances"
    );
    eprintln!(
        "nebula golden: {n} points, max azimuth diff {max_az:.4}°, max xyz diff {:.2} mm, {held} in held last pairs, {shifted} shifted",
        max_xyz * 1e3
    );
}

/// Reads nebula's `VLP16.yaml` (a list of `{ key: value, … }` laser entries, angles in radians,
/// lengths in metres).
fn nebula_calibration() -> Calibration {
    let text = std::fs::read_to_string(format!("{DATA}nebula_VLP16.yaml")).unwrap();
    let mut cal = Calibration::vlp16_default();
    let mut entry: HashMap<String, f64> = HashMap::new();
    let mut seen = 0;
    for line in text.lines() {
        let l = line.trim().trim_end_matches(',');
        if let Some((k, v)) = l.split_once(':') {
            if let Ok(v) = v.trim().parse::<f64>() {
                entry.insert(k.trim().to_string(), v);
            }
        }
        if l.starts_with('}') {
            let id = entry["laser_id"] as usize;
            let las = &mut cal.lasers[id];
            las.rot_correction = entry["rot_correction"];
            las.vert_correction = entry["vert_correction"];
            las.vert_offset_correction = entry["vert_offset_correction"];
            las.dist_correction = entry["dist_correction"];
            las.horiz_offset_correction = entry["horiz_offset_correction"];
            entry.clear();
            seen += 1;
        }
    }
    assert_eq!(seen, 16);
    cal
}

#[test]
fn veloview_xml_calibration_matches_the_manual_table() {
    let xml = std::fs::read_to_string(format!("{DATA}velodyne_default_calib_VLP-16.xml")).unwrap();
    let cal = Calibration::from_veloview_xml(&xml).unwrap();
    let def = Calibration::vlp16_default();
    assert!((cal.distance_resolution - 0.002).abs() < 1e-12);
    for (a, b) in cal.lasers.iter().zip(&def.lasers) {
        assert!((a.vert_correction - b.vert_correction).abs() < 1e-9);
        assert_eq!(a.rot_correction, 0.0);
    }
    assert_eq!(cal.rings(), def.rings());
    // decoding with the XML calibration (which has no vertical offsets) differs from the
    // default only in z, by exactly the manual's offsets
    let dgs = datagrams("sample_velodyne_vlp16_gps.pcap.gz");
    let d = dgs.iter().find(|d| d.is_data_packet()).unwrap();
    let mut a = Vec::new();
    let mut b = Vec::new();
    Decoder::new(DecoderConfig {
        calibration: cal,
        ..Default::default()
    })
    .decode(&d.payload, 0.0, &mut a)
    .unwrap();
    Decoder::new(DecoderConfig::default())
        .decode(&d.payload, 0.0, &mut b)
        .unwrap();
    assert_eq!(a.len(), b.len());
    for (p, q) in a.iter().zip(&b) {
        assert_eq!((p.x, p.y), (q.x, q.y));
        let off = calib::VLP16_VERTICAL_OFFSET_MM[q.laser_id as usize] * 1e-3;
        assert!(((q.z - p.z) as f64 - off).abs() < 1e-6);
    }
}

#[test]
fn model_byte_mismatch_is_an_error_unless_overridden() {
    let dgs = datagrams("sample_velodyne_vlp16_gps.pcap.gz");
    let d = dgs.iter().find(|d| d.is_data_packet()).unwrap();
    let mut patched = d.payload.clone();
    patched[1205] = 0x21; // HDL-32E
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut pts = Vec::new();
    let err = dec.decode(&patched, 0.0, &mut pts).unwrap_err();
    assert_eq!(
        err,
        PacketError::ModelMismatch {
            found: 0x21,
            expected: MODEL_VLP16
        }
    );
    assert_eq!(err.kind(), "model_mismatch");
    assert!(pts.is_empty());
    let mut over = Decoder::new(DecoderConfig {
        allow_model_mismatch: true,
        ..Default::default()
    });
    let info = over.decode(&patched, 0.0, &mut pts).unwrap();
    assert_eq!(info.model, 0x21);
    let mut ok = Vec::new();
    dec.decode(&d.payload, 0.0, &mut ok).unwrap();
    assert_eq!(pts, ok);
    let _ = HostTime::default();
}
