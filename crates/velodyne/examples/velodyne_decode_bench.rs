//! Decodes every data packet of a pcap/pcapng `--repeat` times on one core and prints the
//! rate, as one line of JSON (used by `scripts/bench-velodyne.sh` next to velodyne-decoder).
//!
//! `cargo run --release -p lidarnav-velodyne --example velodyne_decode_bench -- FILE.pcap [REPEAT]`
use lidarnav_velodyne::{Decoder, DecoderConfig, PcapReader};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .ok_or("usage: velodyne_decode_bench FILE.pcap [REPEAT]")?;
    let repeat: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(20);
    let t_read = Instant::now();
    let file = std::fs::File::open(&path)?;
    let mut pkts = Vec::new();
    for d in PcapReader::new(std::io::BufReader::new(file))?.velodyne_only() {
        let d = d?;
        if d.is_data_packet() {
            pkts.push(d.payload);
        }
    }
    let read_s = t_read.elapsed().as_secs_f64();
    let mut dec = Decoder::new(DecoderConfig::default());
    let mut out = Vec::with_capacity(400 * pkts.len());
    let mut points = 0usize;
    let t = Instant::now();
    for _ in 0..repeat {
        out.clear();
        for p in &pkts {
            points += dec.decode(p, 0.0, &mut out)?.points;
        }
    }
    let s = t.elapsed().as_secs_f64();
    println!(
        "{{\"decoder\":\"lidarnav\",\"packets\":{},\"repeat\":{repeat},\"points\":{points},\"seconds\":{s:.6},\"points_per_s\":{:.0},\"pcap_read_seconds\":{read_s:.6}}}",
        pkts.len(),
        points as f64 / s
    );
    Ok(())
}
