//! Real PCD files against values read by an independent reader (scripts/pcd_reference.py:
//! numpy + python-lzf), stored in test-data/clouds/*.reference.txt.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_cloudio::pcd::{read_pcd, PcdData, PcdReadOptions};
use lidarnav_cloudio::read_cloud;
use std::collections::HashMap;

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/clouds/");

struct Reference {
    points: usize,
    min: Vec<f64>,
    max: Vec<f64>,
    extra: Vec<String>,
    samples: HashMap<usize, Vec<f64>>,
}

fn reference(name: &str) -> Reference {
    let text = std::fs::read_to_string(format!("{DIR}{name}")).unwrap();
    let mut r = Reference {
        points: 0,
        min: vec![],
        max: vec![],
        extra: vec![],
        samples: HashMap::new(),
    };
    let nums = |s: &[&str]| {
        s.iter()
            .map(|v| v.parse::<f64>().unwrap())
            .collect::<Vec<_>>()
    };
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t[0] {
            "points" => r.points = t[1].parse().unwrap(),
            "min" => r.min = nums(&t[1..]),
            "max" => r.max = nums(&t[1..]),
            "extra" => r.extra = t[1..].iter().map(|s| s.to_string()).collect(),
            "point" => {
                r.samples.insert(t[1].parse().unwrap(), nums(&t[2..]));
            }
            _ => {}
        }
    }
    r
}

#[test]
fn room_scan_matches_independent_reader() {
    let r = reference("room_scan.reference.txt");
    let f = std::io::BufReader::new(std::fs::File::open(format!("{DIR}room_scan.pcd")).unwrap());
    let got = read_pcd(f, &PcdReadOptions::default()).unwrap();
    assert_eq!(got.header.data, PcdData::BinaryCompressed);
    assert_eq!(got.cloud.len(), 112_586);
    assert_eq!(got.cloud.len(), r.points);
    assert!(got.skipped.counts.is_empty());
    assert!(!got.cloud.has_intensity && !got.cloud.has_ring && !got.cloud.has_time);
    let (lo, hi) = got.cloud.bounds().unwrap();
    for k in 0..3 {
        assert_eq!(lo[k] as f64, r.min[k]);
        assert_eq!(hi[k] as f64, r.max[k]);
    }
    assert!(r.samples.len() >= 6);
    for (&i, v) in &r.samples {
        let p = got.cloud.points[i];
        assert_eq!([p.x as f64, p.y as f64, p.z as f64], v[..3], "point {i}");
    }
    // the path API gives the same cloud
    assert_eq!(
        read_cloud(format!("{DIR}room_scan.pcd")).unwrap(),
        got.cloud
    );
}

#[test]
fn nebula_binary_scan_matches_independent_reader() {
    let r = reference("nebula_vlp16_dual_scan.reference.txt");
    assert_eq!(
        r.extra,
        ["intensity", "channel", "return_type", "time_stamp"]
    );
    let got = read_cloud(format!("{DIR}nebula_vlp16_dual_scan.pcd")).unwrap();
    assert_eq!(got.len(), r.points);
    assert!(got.has_intensity && got.has_ring && got.has_time);
    // nebula numbers return types its own way (6 = identical): not taken as ours
    assert!(!got.has_return_type);
    let (lo, hi) = got.bounds().unwrap();
    for k in 0..3 {
        assert_eq!(lo[k] as f64, r.min[k]);
        assert_eq!(hi[k] as f64, r.max[k]);
    }
    for (&i, v) in &r.samples {
        let p = got.points[i];
        assert_eq!([p.x as f64, p.y as f64, p.z as f64], v[..3], "point {i}");
        assert_eq!(p.intensity as f64, v[3], "intensity of point {i}");
        assert_eq!(p.ring as f64, v[4], "channel of point {i}");
        // time_stamp is U4 nanoseconds
        assert!((p.time - v[6] * 1e-9).abs() < 1e-15, "time of point {i}");
    }
}

#[test]
fn truncated_real_file_is_an_error_naming_the_place() {
    let bytes = std::fs::read(format!("{DIR}room_scan.pcd")).unwrap();
    // header 185 bytes, then the two sizes, then the LZF data
    let csize = u32::from_le_bytes(bytes[185..189].try_into().unwrap()) as usize;
    let end = 193 + csize;
    for cut in [0, 100, 184, 190, 300, end / 2, end - 1] {
        let r = read_pcd(&bytes[..cut], &PcdReadOptions::default());
        let Err(e) = r else {
            panic!("cut at {cut} accepted")
        };
        let msg = e.to_string();
        assert!(msg.contains("byte") || msg.contains("line"), "{msg}");
    }
}
