#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]
use flate2::read::GzDecoder;
use lidarnav_velodyne::{Datagram, PcapReader};
use std::io::Read;

pub const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/velodyne/");

pub fn gunzip(name: &str) -> Vec<u8> {
    let f = std::fs::File::open(format!("{DATA}{name}")).unwrap();
    let mut out = Vec::new();
    GzDecoder::new(f).read_to_end(&mut out).unwrap();
    out
}

pub fn datagrams(pcap_gz: &str) -> Vec<Datagram> {
    let bytes = gunzip(pcap_gz);
    let r = PcapReader::new(&bytes[..]).unwrap().velodyne_only();
    r.map(|d| d.unwrap()).collect()
}

/// One row of a velodyne-decoder `vd_packets.csv.gz`.
#[derive(Clone, Debug)]
pub struct VdRow {
    pub pkt: usize,
    pub host_ts: f64,
    pub toh_us: u32,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub intensity: u8,
    pub time: f64,
    pub column: u32,
    pub ring: u8,
    pub return_type: u8,
}

pub fn vd_rows(name: &str) -> Vec<VdRow> {
    let text = String::from_utf8(gunzip(name)).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "pkt,host_ts,toh_us,x,y,z,intensity,time,column,ring,return_type"
    );
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            VdRow {
                pkt: f[0].parse().unwrap(),
                host_ts: f[1].parse().unwrap(),
                toh_us: f[2].parse().unwrap(),
                x: f[3].parse().unwrap(),
                y: f[4].parse().unwrap(),
                z: f[5].parse().unwrap(),
                intensity: f[6].parse::<f64>().unwrap() as u8,
                time: f[7].parse().unwrap(),
                column: f[8].parse().unwrap(),
                ring: f[9].parse().unwrap(),
                return_type: f[10].parse().unwrap(),
            }
        })
        .collect()
}

/// Smallest difference of two angles in degrees.
pub fn ang_diff_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}
